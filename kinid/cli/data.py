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
    """Describe a recording: format, frames, bodies, rate, missing share per body.

    For a ROS bag: its topics, types and message counts, and each body's alignment.
    """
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
        point = " (position only)" if body["measured"] == "point" else ""
        click.echo(
            f"  {name}{point}: {100 * body['missing_fraction']:.1f} % missing, "
            f"moves over {1e3 * body['position_range_m']:.1f} mm"
        )
    for name, joint in info["joints"].items():
        click.echo(
            f"  joint reading {name}: {100 * joint['missing_fraction']:.1f} % missing, "
            f"from {joint['min']:.4g} to {joint['max']:.4g}"
        )
    meta = dict(recording.meta)
    topics, alignment = meta.pop("topics", None), meta.pop("alignment", None)
    if topics:  # a ROS bag: every topic, and how each body was aligned on the reference
        click.echo(f"  topics (poses in frame {meta.pop('frame', '?')!r}):")
        for topic in topics:
            used = "read" if topic.get("read") else "not read"
            click.echo(
                f"    {topic['topic']}  {topic['type']}  {topic['messages']} messages  {used}"
            )
    if alignment:
        click.echo(f"  aligned on the stamps of {meta.pop('reference', '?')}:")
        for body, stats in alignment.items():
            rate = f"{stats['rate_hz']:g} Hz" if stats.get("rate_hz") else "static"
            click.echo(
                f"    {body}: {stats['messages']} messages, {rate}; {stats['aligned_frames']} "
                f"frames aligned, {stats['gap_frames']} in gaps, {stats['outside_frames']} "
                "outside its time span"
            )
    left_out = meta.pop("tf_frames_left_out", None)
    if left_out:
        click.echo(
            "  tf frames left out (not posed in the bodies' frame: the robot's own tree): "
            + ", ".join(f"{child} (in {parent})" for child, parent in left_out.items())
        )
    extra = {k: v for k, v in meta.items() if k not in ("format", "start_stamp_ns", "gap_periods")}
    if extra:
        click.echo("  " + ", ".join(f"{k}: {v}" for k, v in extra.items()))
