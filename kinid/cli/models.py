"""``kinid show`` and ``kinid convert``: look at a model file, convert it to another format."""

from __future__ import annotations

from pathlib import Path

import click

from kinid.cli.model_options import model_file_options

__all__ = ["show", "convert"]


@click.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
@click.option(
    "--diff",
    "start_path",
    type=click.Path(path_type=Path),
    default=None,
    metavar="START",
    help="Print how MODEL differs from START (a calibration's changes of the joint origins "
    "and lines) [default for a run directory: the model it started from].",
)
@model_file_options()
def show(model_path: Path, start_path: Path | None) -> None:
    """Print a model's frames and joints (q's columns, types, axes, points, limits).

    MODEL may be a run directory: its identified model is shown, with its joint readings'
    offsets and the differences from the model the run started from.
    """
    from kinid.errors import KinidError
    from kinid.model.load import read_spec
    from kinid.model.outline import outline
    from kinid.plugins.manager import joint_types
    from kinid.runs.run_files import find_input, model_options

    report, start_options = None, {}
    run_dir, start_missing = None, None
    if model_path.is_dir():
        run_dir = model_path
        model_path, report = _run_model(model_path)
        source = report["model"].get("source_abs") or report["model"].get("source")
        if start_path is None and source:  # a run on a model built in code has no file
            start_options = model_options(report["model"])
            try:
                start_path = find_input(run_dir, report["model"], "model")
            except KinidError as exc:  # a run moved off the machine it ran on: shown anyway
                start_missing = str(exc)
    spec = read_spec(model_path)
    tree = outline(spec, joint_types())  # checked as a KinematicModel would be; no torch
    click.echo(
        f"model {spec.name!r} from {model_path}: {len(tree.frame_names)} frames, "
        f"{len(tree.dof_names)} DOF"
    )
    click.echo("frames:")
    for index, frame in enumerate(tree.frames):
        depth, parent = 0, tree.parents[index]
        while parent >= 0:
            depth += 1
            parent = tree.parents[parent]
        joints = [tree.joint_specs[slot.module_index].name for slot in tree.frame_joints[index]]
        suffix = f"  [{', '.join(joints)}]" if joints else ""
        click.echo(f"  {'  ' * depth}{frame.name} ({frame.kind}){suffix}")
    click.echo("joints:")
    for name, index in tree.joint_index.items():
        click.echo(f"  {name}: {_joint_line(tree, index)}")
    click.echo("q columns: " + (", ".join(tree.dof_names) or "(none)"))
    if report is not None:
        _echo_readings(report)
    if start_path is not None:  # the differences need the models' poses: torch
        from kinid.model.kinematic_model import KinematicModel
        from kinid.model.load import load_robot

        model = KinematicModel(spec)
        _echo_differences(model, load_robot(start_path, **start_options), start_path)
    elif start_missing is not None:
        click.echo(f"differences from the start model: not shown ({start_missing})")


def _joint_line(tree, index: int) -> str:
    """``revolute axis=(...) point=(...) range=[...]`` of a joint, from its spec as read."""
    import numpy as np

    spec, cls = tree.joint_specs[index], tree.joint_types[index]
    limits = "" if spec.range is None else f" range=[{spec.range[0]:.4g}, {spec.range[1]:.4g}]"
    leader = tree.mimic_of(spec.name)
    mimic = "" if leader is None else f" (mimics {leader[0]}: x{leader[1]:g} {leader[2]:+g})"
    columns = [tree.dof_names[c] for c in tree.joint_columns.get(spec.name, ())]
    norm = float(np.linalg.norm(spec.axis))
    axis = " ".join(f"{v:+.4f}" for v in (spec.axis / norm if norm > 0 else spec.axis))
    point = " ".join(f"{v:+.4f}" for v in spec.pos)
    return f"{cls.type_name}{mimic} axis=({axis}) point=({point}){limits}" + (
        f" q columns: {', '.join(columns)}" if len(columns) > 1 else ""
    )


def _run_model(run_dir: Path) -> tuple[Path, dict]:
    """A run directory's identified model file (its source's format) and its report."""
    import json

    from kinid.errors import ConfigError

    report_path = run_dir / "report.json"
    if not report_path.is_file():
        raise ConfigError(f"{run_dir} is a directory without report.json: not a kinid run")
    try:
        report = json.loads(report_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{report_path} is damaged: not JSON ({exc})") from None
    if not isinstance(report, dict) or not isinstance(report.get("model"), dict):
        raise ConfigError(f"{report_path} is not a kinid report (no model section)")
    source = str(report["model"].get("source") or "")
    order = ("identified.xml", "identified.urdf")
    if not source.endswith(".xml"):
        order = order[::-1]
    for name in order:
        if (run_dir / name).is_file():
            return run_dir / name, report
    raise ConfigError(f"{run_dir} has no identified.urdf or identified.xml")


def _echo_readings(report: dict) -> None:
    readings = report.get("joint_readings")
    if not isinstance(readings, dict) or not isinstance(readings.get("coordinates"), dict):
        return
    click.echo("joint readings (q = scale * reading + offset):")
    for name, entry in readings["coordinates"].items():
        unit = "deg" if "offset_deg" in entry else "mm"
        std = entry.get(f"offset_std_{unit}")
        std_text = "" if std is None else f" ± {std:.2g}"
        undetermined = f"offset_std_{unit}" in entry and std is None  # report.json's null: inf
        if undetermined:
            std_text = " ± inf"
        gauge = " (gauge-dependent)" if entry.get("offset_gauge_dependent") else ""
        gauge += " (not determined by the data)" if undetermined else ""
        folded = " folded into the joint origin" if entry.get("folded") else ""
        scale = "" if entry["scale"] == 1.0 else f", scale {entry['scale']:.6f}"
        click.echo(
            f"  {name}: offset {entry[f'offset_{unit}']:+.4f}{std_text} {unit}{gauge}{scale}"
            f"{folded}"
        )


def _echo_differences(model, start, start_path: Path) -> None:
    from kinid.model.differences import model_differences

    changes = model_differences(model, start)
    click.echo(f"differences from {start_path}:" + ("" if changes else " none"))
    for change in changes:
        if change["kind"] == "origin":
            xyz = " ".join(f"{v:+.3f}" for v in change["xyz_mm"])
            click.echo(
                f"  {change['frame']}: origin moved {change['moved_mm']:.3f} mm ({xyz}), "
                f"turned {change['turned_deg']:.4f} deg"
            )
        elif change["kind"] == "joint":
            click.echo(
                f"  {change['frame']}: joint {change['joint']} line {change['line']}: axis "
                f"turned {change['axis_turned_deg']:.4f} deg, point moved "
                f"{change['point_moved_mm']:.3f} mm"
            )
        else:
            what = change.get("joint", change["frame"])
            click.echo(f"  {what}: {change['kind']}")


@click.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
@click.argument("out_path", metavar="OUT", type=click.Path(path_type=Path))
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
@model_file_options()
@click.option(
    "--floating-base",
    type=click.Choice(["joint", "root"]),
    default="joint",
    show_default=True,
    help="URDF only: a free body as a floating joint from a world link (ROS, yourdfpy), or as "
    "the root link (pinocchio, pytorch-kinematics, which add the floating base themselves).",
)
def convert(model_path: Path, out_path: Path, force: bool, floating_base: str) -> None:
    """Convert MODEL to OUT (the format by OUT's extension: .urdf, .xml, .mjcf, a plugin's).

    The output is checked by its consumer before it is written: MuJoCo compiles an MJCF, yourdfpy
    reads a URDF, and their poses must equal kinid's.
    """
    from kinid.atomic import check_output_file
    from kinid.errors import ModelFileError
    from kinid.model.load import load_robot, model_format_for, model_suffixes, write_model

    try:
        out_format = model_format_for(out_path, writable=True)
    except ModelFileError:
        raise click.BadParameter(
            f"unknown extension {out_path.suffix!r}; "
            f"use one of {', '.join(sorted(model_suffixes(writable=True)))}",
            param_hint="OUT",
        ) from None
    check_output_file(out_path, force)
    model = load_robot(model_path)
    if floating_base != "joint":
        if out_format.name != "urdf":
            raise click.BadParameter("only for a .urdf OUT", param_hint="--floating-base")
        model.to_urdf(out_path, floating_base=floating_base)
    else:
        write_model(model, out_path, out_format.name)
    click.echo(f"wrote {out_path}")
