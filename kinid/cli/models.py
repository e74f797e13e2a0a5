"""``kinid show`` and ``kinid convert``: look at a model file, convert it to another format."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = ["show", "convert"]


@click.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
def show(model_path: Path) -> None:
    """Print a model's frames and joints (q's columns, types, axes, points, limits)."""
    from kinid.model.load import load_robot

    model = load_robot(model_path)
    click.echo(
        f"model {model.name!r} from {model_path}: {len(model.frame_names)} frames, "
        f"{model.n_dof} DOF"
    )
    click.echo("frames:")
    for name in model.frame_names:
        depth = 0
        parent = model.parent(name)
        while parent is not None:
            depth += 1
            parent = model.parent(parent)
        joints = model.frame_joint_names(name)
        suffix = f"  [{', '.join(joints)}]" if joints else ""
        click.echo(f"  {'  ' * depth}{name} ({model.frame_kind(name)}){suffix}")
    click.echo("joints:")
    for name, joint in model.joints().items():
        spec = joint.to_spec()
        limits = "" if spec.range is None else f" range=[{spec.range[0]:.4g}, {spec.range[1]:.4g}]"
        leader = model.mimic_of(name)
        mimic = "" if leader is None else f" (mimics {leader[0]}: x{leader[1]:g} {leader[2]:+g})"
        columns = [model.joint_names[c] for c in model.joint_columns(name)]
        axis = " ".join(f"{v:+.4f}" for v in spec.axis)
        point = " ".join(f"{v:+.4f}" for v in spec.pos)
        click.echo(
            f"  {name}: {joint.type_name}{mimic} axis=({axis}) point=({point}){limits}"
            + (f" q columns: {', '.join(columns)}" if len(columns) > 1 else "")
        )
    click.echo("q columns: " + (", ".join(model.joint_names) or "(none)"))


@click.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
@click.argument("out_path", metavar="OUT", type=click.Path(path_type=Path))
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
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
