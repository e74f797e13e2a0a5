"""``kinid plot``: redraw the figures of an identify or compare output directory."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = ["plot"]


@click.command()
@click.argument("directory", type=click.Path(path_type=Path, exists=True, file_okay=False))
def plot(directory: Path) -> None:
    """Redraw the figures of a `kinid identify` or `kinid compare` output directory."""
    from kinid.errors import DataError
    from kinid.model.load import load_robot
    from kinid.runs.run_files import find_input, model_options, read_json
    from kinid.tools.plotting import plot_axes_3d

    if (directory / "grid.json").exists():
        from kinid.tools.grid import GridTask, write_grid_outputs

        grid = read_json(directory / "grid.json", list)
        try:
            tasks = [GridTask(**t) for t in grid]
        except TypeError as exc:
            raise DataError(
                f"is damaged ({exc}); rerun kinid compare", path=directory / "grid.json"
            ) from None
        write_grid_outputs(directory, tasks)
        click.echo(f"redrew the figures of {directory}")
        return
    report_path = directory / "report.json"
    if not report_path.exists():
        raise DataError(
            "not a kinid identify or compare output (no report.json or grid.json)", path=directory
        )
    report = read_json(report_path, dict)
    model = report.get("model")
    if not isinstance(model, dict) or not model.get("source"):
        raise DataError("is damaged (no model source); rerun kinid identify", path=report_path)
    source = find_input(directory, model, "model")
    identified = directory / "identified.urdf"
    if not identified.is_file():
        raise DataError("no identified.urdf next to report.json", path=directory)

    start = load_robot(source, **model_options(model))
    joints = report.get("joints") if isinstance(report.get("joints"), dict) else None
    plot_axes_3d(start, load_robot(identified), directory / "axes.png", joints=joints)
    click.echo(f"wrote {directory / 'axes.png'}")
