"""The ``kinid`` command line: the click group and the commands of :mod:`kinid.cli`.

Every :class:`kinid.KinidError` raised by a command is turned into a one-line
``click.ClickException`` in :class:`_KinidGroup`, so a user never sees a traceback for bad input.
Each command lives in its own module of :mod:`kinid.cli` and is added to the group here.
Plugins add commands through the ``register_commands(cli)`` hook.

The command modules import what a command needs inside the command, so ``kinid --version``,
``--help``, ``plugins``, ``data`` and ``show MODEL`` never load torch; torch's thread count is
set when a command first imports it (:func:`kinid.threads.configure_threads_on_import`). Ctrl-C
in a command that does not handle it (while torch loads, for one) exits quietly with 130.
"""

from __future__ import annotations

import os
import sys

try:
    import click

    from kinid.cli.compare import compare
    from kinid.cli.data import data_command
    from kinid.cli.evaluate import evaluate
    from kinid.cli.identify import identify
    from kinid.cli.models import convert, show
    from kinid.cli.plot import plot
    from kinid.cli.plugins import plugins
    from kinid.cli.simulate import simulate
    from kinid.cli.view import report_command, view
    from kinid.errors import KinidError
    from kinid.version import __version__
except KeyboardInterrupt:
    # Ctrl-C while the command line loads: it exits quietly with 130, as it does when
    # interrupted later; a program importing this module gets its KeyboardInterrupt
    if os.path.basename(sys.argv[0] if sys.argv else "") in ("kinid", "kinid.exe", "__main__.py"):
        sys.stderr.write("kinid: interrupted\n")
        raise SystemExit(130) from None
    raise

__all__ = ["cli"]


class _KinidGroup(click.Group):
    """A click group that shows kinid errors as one line with a non-zero exit.

    It also takes extra commands from plugins' ``register_commands`` hook.
    """

    def invoke(self, ctx: click.Context):
        from kinid.plugins.manager import load_plugins
        from kinid.threads import configure_threads_on_import

        try:
            configure_threads_on_import()  # no more torch threads than this process has cores
        except KinidError as exc:
            raise click.ClickException(str(exc)) from exc

        pm = load_plugins()
        for notice in pm.notices:  # e.g. a misspelled KINID_DISABLE_PLUGINS name
            click.echo(f"kinid: warning: {notice}", err=True)
        if not pm.failures:
            for name in sorted(set(pm.commands()) & set(self.commands)):
                click.echo(
                    f"kinid: warning: plugin {pm.command_origin(name)!r} adds a command "
                    f"{name!r}, which is kinid's own; the plugin's is not used",
                    err=True,
                )
        try:
            return super().invoke(ctx)
        except KinidError as exc:
            raise click.ClickException(str(exc)) from exc
        except OSError as exc:  # a full disk, a read-only file system... outside kinid's writers
            where = f"{exc.filename}: " if exc.filename else ""
            raise click.ClickException(f"{where}{exc.strerror or exc}") from exc
        except click.UsageError as exc:
            exc.ctx = None  # one line: click prints the usage header only when ctx is set
            raise
        except KeyboardInterrupt:  # not handled by the command (e.g. while torch loads)
            click.echo("kinid: interrupted", err=True)
            ctx.exit(130)

    def _plugin_commands(self) -> dict[str, click.Command]:
        from kinid.plugins.manager import plugin_commands

        try:
            extra = plugin_commands()  # registered once, when the plugins loaded
        except KinidError as exc:  # a broken plugin must not make every command unusable
            click.echo(f"kinid: warning: {exc}", err=True)
            return {}
        return {k: v for k, v in extra.items() if k not in self.commands}

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self._plugin_commands()))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        return super().get_command(ctx, cmd_name) or self._plugin_commands().get(cmd_name)


@click.group(cls=_KinidGroup)
@click.version_option(__version__, prog_name="kinid")
def cli() -> None:
    """Identify kinematic models (joint axes, positions, tracker offsets) from motion data."""


for _command in (
    plugins,
    show,
    convert,
    identify,
    simulate,
    compare,
    plot,
    data_command,
    evaluate,
    report_command,
    view,
):
    cli.add_command(_command)
