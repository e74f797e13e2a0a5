"""The files a finished grid writes: tables, failures and figures.

With one recording, ``--out`` gets ``table.md``, ``table.csv``, the loss curves and, per model,
the axes of its first run and (with several regularizers) the angle trajectories; ``errors.csv``
when runs failed. With several recordings, each ``recordings/RECORDING/`` gets those files for
its runs, and ``--out`` gets the tables over the recordings: ``table.md`` (over recordings, then
per recording, then the failures), ``table.csv`` (over recordings), ``recordings.csv`` (per
recording), ``errors.csv`` and ``val_mse_per_recording.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from kinid.atomic import atomic_write_text
from kinid.tools.grid_summary import (
    csv_table,
    failures,
    failures_markdown,
    markdown_table,
    read_report,
    several_recordings,
    summarize,
    summarize_over_recordings,
)
from kinid.tools.grid_tasks import RECORDINGS_DIR, GridTask

__all__ = ["ERRORS_FILE", "write_grid_outputs"]

ERRORS_FILE = "errors.csv"
"""The failed runs and their errors (only when some failed)."""


def write_grid_outputs(out: str | Path, tasks: Sequence[GridTask]) -> str:
    """Write the tables and figures of a finished grid into ``out`` (see the module's text).

    Returns:
        The markdown of ``out/table.md``.
    """
    from kinid.view.grid_index import write_grid_index

    out = Path(out)
    if not several_recordings(tasks):
        table = _write_recording(out, tasks)
        write_grid_index(out, tasks)  # index.html: the tables, figures, each run's report.html
        return table
    groups: dict[str, list[GridTask]] = {}
    for task in tasks:
        groups.setdefault(task.recording, []).append(task)
    for name, group in groups.items():
        directory = out / RECORDINGS_DIR / name
        directory.mkdir(parents=True, exist_ok=True)
        _write_recording(directory, group)
    over, per = summarize_over_recordings(tasks), summarize(tasks)
    failed = failures(tasks)
    table = (
        f"## Over {len(groups)} recordings (mean ± std of the recordings' means)\n\n"
        + markdown_table(over)
        + "\n## Per recording (mean ± std over the seeds)\n\n"
        + markdown_table(per)
        + ("\n" + failures_markdown(failed) if failed else "")
    )
    atomic_write_text(out / "table.md", table)
    atomic_write_text(out / "table.csv", csv_table(over))
    atomic_write_text(out / "recordings.csv", csv_table(per))
    _write_errors(out, failed)
    values: dict[tuple[str, str], dict[str, list[float]]] = {}
    for task in tasks:
        report = read_report(task)
        runs = values.setdefault(task.cell, {}).setdefault(task.recording, [])
        if report is not None:
            runs.append(report["metrics"].get("val_mse"))
    from kinid.tools.grid_figures import plot_recordings_val_mse

    plot_recordings_val_mse(values, list(groups), out / "val_mse_per_recording.png")
    write_grid_index(out, tasks)
    return table


def _write_errors(directory: Path, failed: list[dict]) -> None:
    path = directory / ERRORS_FILE
    if failed:
        atomic_write_text(path, csv_table(failed))
    else:
        path.unlink(missing_ok=True)  # a rerun fixed them


def _write_recording(directory: Path, tasks: Sequence[GridTask]) -> str:
    """The tables and figures of the runs on one recording, into ``directory``."""
    from kinid.model.load import load_robot
    from kinid.tools.plotting import plot_angle_trajectories, plot_axes_3d, plot_loss_curves

    rows = summarize(tasks)
    failed = failures(tasks)
    table = markdown_table(rows) + ("\n" + failures_markdown(failed) if failed else "")
    atomic_write_text(directory / "table.md", table)
    atomic_write_text(directory / "table.csv", csv_table(rows))
    _write_errors(directory, failed)
    runs: dict[tuple[str, str], list[GridTask]] = {}
    for task in tasks:
        if read_report(task) is not None:
            runs.setdefault(task.cell, []).append(task)
    if runs:
        plot_loss_curves(
            {cell: [Path(t.out) for t in done] for cell, done in runs.items()},
            directory / "loss_curves.png",
        )
    for label in sorted({t.label for t in tasks}):
        first = {reg: done[0] for (model, reg), done in runs.items() if model == label}
        if not first:
            continue
        reg, task = sorted(first.items())[0]
        plot_axes_3d(
            load_robot(task.robot),
            load_robot(Path(task.out) / "identified.urdf"),
            directory / f"axes_{label}.png",
            title=f"{label} ({reg}, seed {task.seed}): initial vs identified",
            joints=(read_report(task) or {}).get("joints"),
        )
        if len(first) > 1:
            plot_angle_trajectories(
                {reg: Path(t.out) for reg, t in sorted(first.items())},
                directory / f"angles_{label}.png",
            )
    return table
