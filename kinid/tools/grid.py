"""A grid of identification runs on one recording: models × regularizers × seeds.

The grid is a list of :class:`GridTask` values, each a complete, picklable description of one
run; :func:`run_task` runs one of them and writes its output directory. Running the grid is
mapping :func:`run_task` over the tasks with an executor — :func:`run_grid` uses a local process
pool (``jobs`` processes, one torch thread each), and a cluster engine can map the same function
over the same tasks. :func:`summarize` reads the finished run directories back and aggregates
them (mean ± standard deviation per model × regularizer cell); :func:`write_grid_outputs` writes
the grid's tables and figures.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import statistics
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

__all__ = [
    "GridTask",
    "make_grid",
    "task_config",
    "run_task",
    "run_grid",
    "summarize",
    "markdown_table",
    "csv_table",
    "model_labels",
    "write_grid_outputs",
]

METRICS = ("val_mse", "val_pos_rmse_mm", "val_rot_rmse_deg", "train_mse")


@dataclass(frozen=True)
class GridTask:
    """One run of the grid (all paths absolute; JSON- and pickle-friendly).

    Attributes:
        robot: Model file.
        data: Recording file.
        reg: Regularizer name.
        seed: Seed.
        out: The run's output directory.
        label: The model's label in tables (its file stem unless given).
        config: Extra :class:`kinid.identify.config.IdentifyConfig` fields (``epochs``,
            ``encoder``...), as :meth:`~kinid.identify.config.IdentifyConfig.from_options` takes.
        read: Keyword arguments of :func:`kinid.read_recording` (``units``, ``mapping``...).
    """

    robot: str
    data: str
    reg: str
    seed: int
    out: str
    label: str
    config: dict = field(default_factory=dict)
    read: dict = field(default_factory=dict)

    @property
    def cell(self) -> tuple[str, str]:
        """The table cell this run belongs to: ``(model label, regularizer)``."""
        return self.label, self.reg


def make_grid(
    robots: Sequence[str | Path],
    data: str | Path,
    regs: Sequence[str],
    seeds: int | Sequence[int],
    out: str | Path,
    *,
    labels: Sequence[str] | None = None,
    config: dict | None = None,
    read: dict | None = None,
) -> list[GridTask]:
    """Every (model, regularizer, seed) combination as a task writing under ``out/runs``.

    Raises:
        ConfigError: ``config`` is not a valid configuration (:func:`task_config`).
    """
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    labels = list(labels) if labels else [Path(r).stem for r in robots]
    if len(set(labels)) != len(labels):
        raise ValueError(f"model labels must be unique, got {labels}")
    root = Path(out).resolve() / "runs"
    tasks = [
        GridTask(
            robot=str(Path(robot).resolve()),
            data=str(Path(data).resolve()),
            reg=reg,
            seed=seed,
            out=str(root / f"{label}-{reg}-{seed}"),
            label=label,
            config=dict(config or {}),
            read=dict(read or {}),
        )
        for robot, label in zip(robots, labels, strict=True)
        for reg in regs
        for seed in seed_list
    ]
    for task in tasks:
        task_config(task)  # a bad option fails here, not in every worker
    return tasks


def task_config(task: GridTask):
    """The :class:`kinid.identify.config.IdentifyConfig` of a task (its ``config``, reg, seed).

    Raises:
        ConfigError: An unknown option, a value of the wrong type or out of range.
    """
    from kinid.identify.config import IdentifyConfig

    return IdentifyConfig.from_options({**task.config, "reg": task.reg, "seed": task.seed})


def run_task(task: GridTask) -> dict:
    """Run one task and write its output directory; returns a short result record.

    Errors are not raised: they are returned in the record (``error``) so one failing cell does not
    stop a grid.
    """
    import torch

    from kinid.errors import KinidError
    from kinid.identify.run import identify
    from kinid.model.load import load_robot
    from kinid.recording.io import read_recording
    from kinid.runs.outputs import write_run

    torch.set_num_threads(1)
    record = {"task": asdict(task)}
    try:
        config = task_config(task)
        recording = read_recording(task.data, **task.read)
        run = identify(load_robot(task.robot), recording, config)
        write_run(run, task.out, force=True)
        record["metrics"] = {k: run.report["metrics"].get(k) for k in METRICS}
        record["seconds"] = run.timing["total"]
    except KinidError as exc:
        record["error"] = str(exc)
    return record


def run_grid(
    tasks: Sequence[GridTask],
    jobs: int | None = None,
    executor: Executor | None = None,
    progress: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run every task, ``jobs`` at a time (default: the machine's cores), in task order.

    Args:
        tasks: The grid.
        jobs: Worker processes for the default local pool.
        executor: Any :class:`concurrent.futures.Executor` (a cluster's) to use instead.
        progress: Called with each finished record.
    """
    own = executor is None
    if own:
        executor = ProcessPoolExecutor(max_workers=jobs or os.cpu_count() or 1)
    try:
        futures = [executor.submit(run_task, task) for task in tasks]
        records = []
        for future in futures:
            record = future.result()
            records.append(record)
            if progress is not None:
                progress(record)
        return records
    finally:
        if own:
            executor.shutdown()


def _mean_std(values: Iterable[float]) -> tuple[float, float, int]:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return math.nan, math.nan, 0
    std = statistics.stdev(finite) if len(finite) > 1 else 0.0
    return statistics.fmean(finite), std, len(finite)


def summarize(tasks: Sequence[GridTask]) -> list[dict]:
    """One row per (model, regularizer) cell from the tasks' ``report.json`` files."""
    cells: dict[tuple[str, str], list[dict]] = {}
    for task in tasks:
        path = Path(task.out) / "report.json"
        report = json.loads(path.read_text()) if path.exists() else None
        cells.setdefault(task.cell, []).append(report)
    rows = []
    for (label, reg), reports in cells.items():
        done = [r for r in reports if r is not None]
        row = {"model": label, "reg": reg, "runs": len(done), "failed": len(reports) - len(done)}
        for metric in METRICS:
            mean, std, _ = _mean_std(r["metrics"].get(metric) for r in done)
            row[f"{metric}_mean"], row[f"{metric}_std"] = mean, std
        mean, std, _ = _mean_std(r["timing"].get("total") for r in done)
        row["seconds_mean"], row["seconds_std"] = mean, std
        rows.append(row)
    return rows


def markdown_table(rows: Sequence[dict], reference: dict | None = None) -> str:
    """The summary as a markdown table; ``reference`` maps ``(model, reg)`` to a paper value."""
    header = [
        "model",
        "reg",
        "runs",
        "val_mse",
        "position RMSE (mm)",
        "rotation RMSE (deg)",
        "time (s)",
    ]
    if reference:
        header.insert(4, "paper val_mse")
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        cells = [
            row["model"],
            row["reg"],
            f"{row['runs']}" + (f" ({row['failed']} failed)" if row["failed"] else ""),
            f"{row['val_mse_mean']:.3g} ± {row['val_mse_std']:.2g}",
            f"{row['val_pos_rmse_mm_mean']:.2f} ± {row['val_pos_rmse_mm_std']:.2f}",
            f"{row['val_rot_rmse_deg_mean']:.2f} ± {row['val_rot_rmse_deg_std']:.2f}",
            f"{row['seconds_mean']:.0f}",
        ]
        if reference:
            value = reference.get((row["model"], row["reg"]))
            cells.insert(4, "" if value is None else f"{value:.2g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_table(rows: Sequence[dict]) -> str:
    """The summary as CSV (one row per cell, every mean and std)."""
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return buffer.getvalue()


def model_labels(robots: Sequence[str | Path]) -> list[str]:
    """The grid's label of each model: its file stem, numbered when two stems are the same."""
    stems = [Path(r).stem for r in robots]
    if len(set(stems)) == len(stems):
        return stems
    return [f"{i}-{stem}" for i, stem in enumerate(stems)]


def write_grid_outputs(out: Path, tasks: Sequence[GridTask]) -> str:
    """Write table.md, table.csv and the figures of a finished grid into ``out``.

    The figures are the loss curves of every run and, per model, the axes of its first run
    against the starting model and (with several regularizers) the angle trajectories.

    Returns:
        The markdown table.
    """
    from kinid.model.load import load_robot
    from kinid.tools.plotting import plot_angle_trajectories, plot_axes_3d, plot_loss_curves

    rows = summarize(tasks)
    table = markdown_table(rows)
    (out / "table.md").write_text(table)
    (out / "table.csv").write_text(csv_table(rows))
    runs: dict = {}
    for task in tasks:
        if (Path(task.out) / "report.json").exists():
            runs.setdefault(task.cell, []).append(Path(task.out))
    if runs:
        plot_loss_curves(runs, out / "loss_curves.png")
    for label in sorted({t.label for t in tasks}):
        first = {reg: dirs[0] for (model, reg), dirs in runs.items() if model == label}
        if not first:
            continue
        robot = next(t.robot for t in tasks if t.label == label)
        reg, run_dir = sorted(first.items())[0]
        plot_axes_3d(
            load_robot(robot),
            load_robot(run_dir / "identified.urdf"),
            out / f"axes_{label}.png",
            title=f"{label} ({reg}, seed 0): initial vs identified",
        )
        if len(first) > 1:
            plot_angle_trajectories(
                {reg: d for reg, d in sorted(first.items())}, out / f"angles_{label}.png"
            )
    return table
