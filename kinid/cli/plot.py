"""``kinid plot``: redraw the figures of an identify or compare output directory."""

from __future__ import annotations

import json
from pathlib import Path

import click

__all__ = ["plot"]


@click.command()
@click.argument("directory", type=click.Path(path_type=Path, exists=True, file_okay=False))
def plot(directory: Path) -> None:
    """Redraw the figures of a `kinid identify` or `kinid compare` output directory."""
    from kinid.errors import DataError
    from kinid.model.load import load_robot
    from kinid.tools.grid import GridTask, write_grid_outputs
    from kinid.tools.plotting import plot_axes_3d

    if (directory / "grid.json").exists():
        tasks = [GridTask(**t) for t in json.loads((directory / "grid.json").read_text())]
        write_grid_outputs(directory, tasks)
        click.echo(f"redrew the figures of {directory}")
        return
    report_path = directory / "report.json"
    if not report_path.exists():
        raise DataError(
            "not a kinid identify or compare output (no report.json or grid.json)", path=directory
        )
    report = json.loads(report_path.read_text())
    source = report["model"]["source"]
    plot_axes_3d(
        load_robot(source), load_robot(directory / "identified.urdf"), directory / "axes.png"
    )
    click.echo(f"wrote {directory / 'axes.png'}")
