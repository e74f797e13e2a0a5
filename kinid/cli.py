"""The ``kinid`` command line.

Every :class:`kinid.KinidError` raised by a command is turned into a one-line
``click.ClickException`` in :class:`_KinidGroup`, so a user never sees a traceback for bad input.
Plugins add commands through the ``register_commands(cli)`` hook.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from kinid import __version__
from kinid.errors import KinidError

__all__ = ["cli"]


class _KinidGroup(click.Group):
    """A click group that shows kinid errors as one line with a non-zero exit.

    It also takes extra commands from plugins' ``register_commands`` hook.
    """

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except KinidError as exc:
            raise click.ClickException(str(exc)) from exc

    def _plugin_commands(self) -> dict[str, click.Command]:
        from kinid.plugins import get_plugin_manager

        extra = click.Group()
        try:
            get_plugin_manager().hook.register_commands(cli=extra)
        except KinidError as exc:  # a broken plugin must not make every command unusable
            click.echo(f"kinid: warning: {exc}", err=True)
        return {k: v for k, v in extra.commands.items() if k not in self.commands}

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self._plugin_commands()))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        return super().get_command(ctx, cmd_name) or self._plugin_commands().get(cmd_name)


@click.group(cls=_KinidGroup)
@click.version_option(__version__, prog_name="kinid")
def cli() -> None:
    """Identify kinematic models (joint axes, positions, tracker offsets) from motion data."""


@cli.command()
@click.option("--all", "show_all", is_flag=True, help="Include kinid's built-in plugins.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def plugins(show_all: bool, as_json: bool) -> None:
    """List installed plugins: name, hooks, version."""
    from kinid.plugins import list_plugins

    infos = list_plugins(include_builtin=show_all)
    if as_json:
        rows = [
            {"name": i.name, "hooks": list(i.hooks), "version": i.version, "builtin": i.builtin}
            for i in infos
        ]
        click.echo(json.dumps(rows, indent=2))
        return
    if not infos:
        click.echo("no third-party plugins installed (use --all to include built-ins)")
        return
    width = max(len(i.name) for i in infos)
    for info in infos:
        tag = " (built-in)" if info.builtin else ""
        click.echo(f"{info.name:<{width}}  {info.version or '?':<10} {', '.join(info.hooks)}{tag}")


@cli.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
def show(model_path: Path) -> None:
    """Print a model's frames and joints (q's columns, types, axes, points, limits)."""
    from kinid.loader import load_robot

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


@cli.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
@click.argument("out_path", metavar="OUT", type=click.Path(path_type=Path))
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
def convert(model_path: Path, out_path: Path, force: bool) -> None:
    """Convert MODEL to OUT (URDF ↔ MJCF by OUT's extension: .urdf, .xml, .mjcf)."""
    from kinid.io.atomic import check_output_file
    from kinid.loader import MODEL_SUFFIXES, load_robot

    kind = MODEL_SUFFIXES.get(out_path.suffix.lower())
    if kind is None:
        raise click.BadParameter(
            f"unknown extension {out_path.suffix!r}; "
            f"use one of {', '.join(sorted(MODEL_SUFFIXES))}",
            param_hint="OUT",
        )
    check_output_file(out_path, force)
    model = load_robot(model_path)
    if kind == "urdf":
        model.to_urdf(out_path)
    else:
        model.to_mjcf(out_path)
    click.echo(f"wrote {out_path}")
