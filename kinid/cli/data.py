"""``kinid data``: describe a recording."""

from __future__ import annotations

import json
from pathlib import Path

import click

__all__ = ["data_command"]


@click.command("data")
@click.argument("data_path", metavar="DATA", type=click.Path(path_type=Path))
@click.option("--format", "data_format", default=None, help="Data format [default: detected].")
@click.option("--units", type=click.Choice(["m", "cm", "mm"]), default=None)
@click.option("--allow-pickle", is_flag=True, help="Allow a pickled .npy (trusted files only).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def data_command(data_path: Path, data_format, units, allow_pickle: bool, as_json: bool) -> None:
    """Describe a recording: format, frames, bodies, rate, missing share per body."""
    from kinid.recording.io import read_recording
    from kinid.recording.statistics import recording_statistics

    recording = read_recording(
        data_path, format=data_format, units=units, allow_pickle=allow_pickle
    )
    info = {"file": str(data_path), **recording_statistics(recording)}
    if as_json:
        click.echo(json.dumps(info, indent=2, default=str))
        return
    click.echo(f"{data_path}: {info['format']}, {recording.summary()}")
    click.echo(f"  units in the file: {recording.units} (poses are read in metres)")
    for name, body in info["bodies"].items():
        click.echo(
            f"  {name}: {100 * body['missing_fraction']:.1f} % missing, "
            f"moves over {1e3 * body['position_range_m']:.1f} mm"
        )
    extra = {k: v for k, v in recording.meta.items() if k != "format"}
    if extra:
        click.echo("  " + ", ".join(f"{k}: {v}" for k, v in extra.items()))
