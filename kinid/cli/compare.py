"""``kinid compare``: a grid of models × regularizers × seeds on one recording."""

from __future__ import annotations

import json
from pathlib import Path

import click

from kinid.cli.options import parse_map

__all__ = ["compare"]


@click.command()
@click.option(
    "--robot",
    "robots",
    required=True,
    multiple=True,
    type=click.Path(path_type=Path),
    help="Starting model (repeatable: one grid row per model).",
)
@click.option(
    "--data",
    "data",
    required=True,
    type=click.Path(path_type=Path),
    help="The recording every run uses.",
)
@click.option(
    "--reg",
    "regs",
    multiple=True,
    default=("ae", "ica", "vae"),
    show_default=True,
    help="Regularizers (repeatable).",
)
@click.option(
    "--seeds",
    type=click.IntRange(min=1),
    default=3,
    show_default=True,
    help="Independent runs per cell (seeds 0..N-1).",
)
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Runs in parallel [default: the number of CPU cores].",
)
@click.option("--out", "out", required=True, type=click.Path(path_type=Path))
@click.option("--force", is_flag=True, help="Replace a non-empty --out directory.")
@click.option("--epochs", type=click.IntRange(min=0), default=300, show_default=True)
@click.option(
    "--init",
    type=click.Choice(["auto", "file", "functional"]),
    default="auto",
    show_default=True,
    help="Starting geometry of every run (as for identify).",
)
@click.option(
    "--refine/--no-refine",
    default=False,
    show_default=True,
    help="Add the refinement to every run (the paper's experiments are the autoencoder alone).",
)
@click.option("--encoder", default="mlp", show_default=True)
@click.option("--map", "mapping", multiple=True, metavar="DATA=MODEL")
@click.option("--units", type=click.Choice(["m", "cm", "mm"]), default=None)
@click.option("--format", "data_format", default=None)
@click.option("-q", "--quiet", is_flag=True)
def compare(
    robots,
    data,
    regs,
    seeds,
    jobs,
    out,
    force,
    epochs,
    init,
    refine,
    encoder,
    mapping,
    units,
    data_format,
    quiet,
) -> None:
    """Run a grid of models × regularizers × seeds on one recording; tables and figures."""
    import shutil

    from kinid.model.load import load_robot
    from kinid.plugins.manager import regularizers
    from kinid.recording.io import read_recording
    from kinid.runs.layout import check_output_dir
    from kinid.tools.grid import make_grid, model_labels, run_grid, write_grid_outputs

    check_output_dir(out, force)
    for reg in regs:
        regularizers().get(reg, context="--reg")
    read = {"format": data_format, "units": units, "mapping": parse_map(mapping) or None}
    recording = read_recording(data, **read)  # fail early on bad data
    for robot in robots:
        load_robot(robot)
    if not quiet:
        click.echo(f"data: {data}: {recording.summary()}", err=True)
    labels = model_labels(robots)
    tasks = make_grid(
        robots,
        data,
        list(regs),
        seeds,
        out,
        labels=labels,
        config={"epochs": epochs, "encoder": encoder, "init": init, "refine": refine},
        read=read,
    )
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / "grid.json").write_text(json.dumps([t.__dict__ for t in tasks], indent=2) + "\n")
    done = [0]

    def progress(record):
        done[0] += 1
        if quiet:
            return
        task = record["task"]
        what = (
            f"error: {record['error']}"
            if "error" in record
            else f"val_mse {record['metrics']['val_mse']:.3g} in {record['seconds']:.0f} s"
        )
        click.echo(
            f"[{done[0]}/{len(tasks)}] {task['label']} {task['reg']} seed {task['seed']}: {what}",
            err=True,
        )

    run_grid(tasks, jobs=jobs, progress=progress)
    table = write_grid_outputs(out, tasks)
    if not quiet:
        click.echo(table)
        click.echo(f"wrote {out}/: table.md, table.csv, figures, runs/")
