"""``kinid view`` (the live 3D viewer on localhost) and ``kinid report`` (``report.html``)."""

from __future__ import annotations

import time
from pathlib import Path

import click

from kinid.cli.model_options import model_file_options, parse_packages, parse_xacro_args

__all__ = ["report_command", "view"]


@click.command()
@click.argument("target", type=click.Path(path_type=Path, exists=True))
@click.option("--data", type=click.Path(path_type=Path, exists=True), help="A recording to play.")
@click.option(
    "--port",
    type=click.IntRange(0, 65535),
    default=0,
    show_default=True,
    help="Port on 127.0.0.1 (0: a free one).",
)
@click.option("--no-open", is_flag=True, help="Print the URL only; do not open a browser.")
@click.option(
    "--frames",
    type=click.IntRange(1),
    default=3000,
    show_default=True,
    help="Frames of the recording kept for the playback, spread evenly.",
)
@model_file_options(keep=True)
def view(
    target: Path,
    data: Path | None,
    port: int,
    no_open: bool,
    frames: int,
    xacro_args: tuple[str, ...],
    packages: tuple[str, ...],
) -> None:
    """Open a run directory (or MODEL [--data RECORDING]) in an interactive 3D view.

    The page is served on localhost until Ctrl-C: the model as its file draws it, the start and
    identified joint lines with their uncertainty, the recording played on a timeline, the
    joint angles, and for a calibration each pose's residual before and after. MODEL --data
    RECORDING, with no run, shows the model's prediction at the recording's joint readings, or
    else kinid's initial guess (a few seconds), and says which. A xacro MODEL expands with
    --xacro-arg and finds its packages with --package; a run directory's model is read with the
    options the run was given.
    """
    from kinid.view.server import ViewServer

    start = time.perf_counter()
    if target.is_dir():
        build = lambda: _run_page(target, frames)  # noqa: E731
    else:
        options = {"xacro_args": parse_xacro_args(xacro_args), "packages": parse_packages(packages)}
        build = lambda: _model_page(target, data, options)  # noqa: E731
    with ViewServer(build, port) as server:
        click.echo(f"kinid view: {server.url}  (Ctrl-C to stop)")
        if not no_open:
            import webbrowser

            webbrowser.open(server.url)
        thread_error = None
        try:
            import threading

            threading.Thread(target=server.serve_forever, daemon=True).start()
            thread_error = server.wait_ready()
            if thread_error is not None:
                raise click.ClickException(thread_error)
            click.echo(f"kinid view: ready in {time.perf_counter() - start:.1f} s", err=True)
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
        finally:
            server.httpd.shutdown()


def _run_page(directory: Path, frames: int) -> str:
    from kinid.view.report import load_run_dir, parts_page

    return parts_page(load_run_dir(directory), directory, max_frames=frames)


def _model_page(model: Path, data: Path | None, options: dict) -> str:
    from kinid.view.report import model_page

    return model_page(model, data, **options)


@click.command("report")
@click.argument("directory", type=click.Path(path_type=Path, exists=True, file_okay=False))
@click.option("--html", "html", is_flag=True, help="Write report.html (the only form so far).")
@click.option(
    "--out",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Where to write it (default: DIRECTORY/report.html).",
)
def report_command(directory: Path, html: bool, out: Path | None) -> None:
    """Write report.html of a run directory (for runs made before kinid wrote it)."""
    from kinid.view.report import write_dir_html

    start = time.perf_counter()
    path = write_dir_html(directory, out)
    size = path.stat().st_size / 1e6
    click.echo(f"wrote {path} ({size:.1f} MB, {time.perf_counter() - start:.1f} s)")
