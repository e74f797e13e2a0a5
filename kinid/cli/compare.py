"""``kinid compare``: a grid of models × regularizers × seeds on one recording or many."""

from __future__ import annotations

import contextlib
from pathlib import Path

import click

from kinid.cli.model_options import model_file_options
from kinid.cli.options import parse_map

__all__ = ["compare"]


@click.command()
@click.option(
    "--robot",
    "robots",
    required=True,
    multiple=True,
    type=click.Path(path_type=Path),
    help="Starting model (repeatable: one grid row per model; a xacro expands with --xacro-arg "
    "and --package, in every run).",
)
@model_file_options()
@click.option(
    "--data",
    "data",
    required=True,
    multiple=True,
    metavar="PATH|GLOB",
    help="Recording (repeatable; a quoted glob such as 'subjects/*/take*.npz' adds every "
    "match). With several, the grid runs on each and is summarised per and over recordings.",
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
    help="Runs in parallel in the local process pool [default: the number of CPU cores].",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run on an existing Dask cluster: its scheduler's address, tcp://HOST:PORT "
    '(needs pip install "kinid[cluster]"; --out must be on a filesystem the workers share).',
)
@click.option(
    "--cluster",
    default=None,
    metavar="local:N",
    help="Run on a Dask cluster of N worker processes started on this machine for the grid.",
)
@click.option("--out", "out", required=True, type=click.Path(path_type=Path))
@click.option(
    "--force",
    is_flag=True,
    help="Start over in a non-empty --out. Without it, rerunning the same command in the same "
    "--out runs only the runs that did not finish (missing or failed).",
)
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
@click.option(
    "-E",
    "--encoder-option",
    "encoder_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Encoder option of every run, repeatable (as for identify): -E hidden=256,256,128,64.",
)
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
    scheduler,
    cluster,
    out,
    force,
    epochs,
    init,
    refine,
    encoder,
    encoder_options,
    mapping,
    units,
    data_format,
    quiet,
) -> None:
    """Run a grid of models × regularizers × seeds on one recording or many; tables, figures.

    Rerunning the same command with the same --out finishes the grid: runs that finished are
    kept, the missing and failed ones run.
    """
    from kinid.cli.progress import GridProgress
    from kinid.model.load import load_robot
    from kinid.options import parse_key_values
    from kinid.plugins.manager import regularizers
    from kinid.recording.io import read_recording
    from kinid.tools.grid import (
        check_executor_options,
        describe_elsewhere,
        expand_recordings,
        grid_executor,
        make_grid,
        model_labels,
        open_grid_dir,
        plan_grid_dir,
        run_grid,
        write_grid_outputs,
    )

    def say(text: str) -> None:
        if not quiet:
            click.echo(text, err=True)

    check_executor_options(jobs=jobs, scheduler=scheduler, cluster=cluster)
    paths = expand_recordings(data)
    read = {"format": data_format, "units": units, "mapping": parse_map(mapping) or None}
    tasks = make_grid(
        robots,
        paths,
        list(regs),
        seeds,
        out,
        labels=model_labels(robots),
        config={
            "epochs": epochs,
            "encoder": encoder,
            "encoder_options": parse_key_values(encoder_options, "--encoder-option"),
            "init": init,
            "refine": refine,
        },
        read=read,
    )
    plan = plan_grid_dir(out, tasks, force)  # refuses another grid's --out before any work
    for reg in regs:
        regularizers().get(reg, context="--reg")
    for path in dict.fromkeys(t.data for t in plan.pending):  # fail early on bad data
        say(f"data: {path}: {read_recording(path, **read).summary()}")
    for robot in dict.fromkeys(t.robot for t in plan.pending):
        load_robot(robot)
    with contextlib.ExitStack() as stack:
        executor, where = None, None
        if plan.pending:  # an unreachable scheduler fails here, before --out is written
            executor, where = stack.enter_context(
                grid_executor(jobs=jobs, scheduler=scheduler, cluster=cluster)
            )
        open_grid_dir(out, tasks, plan)
        if plan.finished:
            rest = f"running the other {len(plan.pending)}" if plan.pending else "nothing to run"
            say(
                f"{out}: {len(plan.finished)} of {len(tasks)} runs finished before and are kept; "
                f"{rest} (--force starts over)"
            )
        progress = GridProgress(
            len(plan.pending),
            skipped=len(plan.finished),
            quiet=quiet,
            show_recording=len(paths) > 1,
        )

        def waited_for(record: dict) -> None:  # another command on this --out ran it
            progress.total -= 1

        records = []
        if plan.pending:
            say(f"running {len(plan.pending)} runs on {where}")
            records = run_grid(
                plan.pending,
                jobs=jobs,
                executor=executor,
                progress=progress,
                tick=progress.tick,
                elsewhere=waited_for,
            )
        progress.close()
        for line in describe_elsewhere(records):
            say(line)
    table = write_grid_outputs(out, tasks)
    if not quiet:
        click.echo(table)
        where = "recordings.csv, recordings/*/runs/" if len(paths) > 1 else "runs/"
        click.echo(f"wrote {out}/: table.md, table.csv, index.html, figures, {where}")
