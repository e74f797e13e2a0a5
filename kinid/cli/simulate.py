"""``kinid simulate``: a synthetic recording of a model, its true joints and a start model."""

from __future__ import annotations

import json
from pathlib import Path

import click

from kinid.cli.model_options import model_file_options

__all__ = ["simulate"]


@click.command()
@click.option(
    "--robot",
    "robot",
    required=True,
    type=click.Path(path_type=Path),
    help="The true model (URDF, MJCF or xacro).",
)
@model_file_options()
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(path_type=Path),
    help="Directory for data.npz and truth.json.",
)
@click.option("--frames", type=click.IntRange(min=1), default=5000, show_default=True)
@click.option(
    "--rate",
    type=click.FloatRange(min=0, min_open=True),
    default=100.0,
    show_default=True,
    help="Frame rate (Hz).",
)
@click.option("--noise-mm", type=click.FloatRange(min=0), default=0.5, show_default=True)
@click.option("--noise-deg", type=click.FloatRange(min=0), default=0.2, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--track",
    default=None,
    metavar="BODIES",
    help="Comma-separated bodies to record [default: the root and every moving body].",
)
@click.option(
    "--dropout",
    type=click.FloatRange(0, 1, max_open=True),
    default=0.0,
    show_default=True,
    help="Share of frames each body is missing (gaps of 5-50 frames).",
)
@click.option(
    "--tracker-offsets",
    is_flag=True,
    help="Record each body through an unknown cluster frame (<= 25°, <= 3 cm from the body).",
)
@click.option(
    "--perturb-deg",
    type=click.FloatRange(min=0),
    default=0.0,
    show_default=True,
    help="Tilt of every joint axis in start.urdf / start.xml.",
)
@click.option(
    "--perturb-mm",
    type=click.FloatRange(min=0),
    default=0.0,
    show_default=True,
    help="Shift of every joint point in start.urdf / start.xml.",
)
@click.option("--force", is_flag=True, help="Replace a non-empty --out directory.")
def simulate(
    robot,
    out,
    frames,
    rate,
    noise_mm,
    noise_deg,
    seed,
    track,
    dropout,
    tracker_offsets,
    perturb_deg,
    perturb_mm,
    force,
) -> None:
    """Synthetic recording of --robot (data.npz), its true joints (truth.json), a start model.

    start.urdf / start.xml are --robot with its axes tilted by --perturb-deg and its points moved
    by --perturb-mm: what a user would start `kinid identify` from.
    """
    from kinid.atomic import atomic_write_text, replace_dir_atomically
    from kinid.errors import ExportError
    from kinid.model.load import load_robot
    from kinid.recording.io import write_recording
    from kinid.runs.layout import check_output_dir
    from kinid.tools.simulate import perturb
    from kinid.tools.simulate import simulate as run_simulate

    check_output_dir(out, force, inputs=(robot,))
    model = load_robot(robot)
    bodies = None if track is None else [b.strip() for b in track.split(",") if b.strip()]
    recording, truth, _ = run_simulate(
        model,
        frames,
        rate=rate,
        noise_mm=noise_mm,
        noise_deg=noise_deg,
        seed=seed,
        track=bodies,
        dropout=dropout,
        tracker_offsets=tracker_offsets,
    )
    start = perturb(model, perturb_deg, perturb_mm, seed=seed)
    written = ["data.npz", "truth.json"]

    def write(staging: Path) -> None:
        write_recording(recording, staging / "data.npz")
        atomic_write_text(staging / "truth.json", json.dumps(truth, indent=2) + "\n")
        for name, writer in (("start.urdf", start.to_urdf), ("start.xml", start.to_mjcf)):
            try:
                writer(staging / name)
                written.append(name)
            except ExportError as exc:
                click.echo(f"kinid: warning: {name} not written: {exc}", err=True)

    replace_dir_atomically(out, write)
    click.echo(f"wrote {out}/: {', '.join(written)} ({recording.summary()})")
