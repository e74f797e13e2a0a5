"""The numbers of a grid: mean ± std per cell, per recording and over recordings; its failures.

Everything is read back from the run directories (``report.json``, ``error.json``), so a table
can be redrawn at any time (``kinid plot``). :func:`summarize` gives one row per (model,
regularizer) cell — per recording when the grid has several — and
:func:`summarize_over_recordings` one row per cell over the recordings (mean ± std of the
recordings' means). :func:`markdown_table` and :func:`csv_table` format rows;
:func:`failures` and :func:`failures_markdown` list the failed runs with their errors.
"""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path

from kinid.runs.layout import REPORT_FILE
from kinid.tools.grid_state import read_failure
from kinid.tools.grid_tasks import METRICS, GridTask

__all__ = [
    "csv_table",
    "failures",
    "failures_markdown",
    "markdown_table",
    "read_report",
    "several_recordings",
    "summarize",
    "summarize_over_recordings",
]


def several_recordings(tasks: Sequence[GridTask]) -> bool:
    """Whether the grid runs on more than one recording."""
    return len({t.data for t in tasks}) > 1


def read_report(task: GridTask) -> dict | None:
    """The task's ``report.json``, or None when the run did not finish."""
    path = Path(task.out) / REPORT_FILE
    if not path.exists():
        return None
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return report if isinstance(report, dict) and "metrics" in report else None


def _mean_std(values: Iterable[float | None]) -> tuple[float, float]:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return math.nan, math.nan
    std = statistics.stdev(finite) if len(finite) > 1 else 0.0
    return statistics.fmean(finite), std


def _cell_row(head: dict, reports: list[dict | None]) -> dict:
    done = [r for r in reports if r is not None]
    row = {**head, "runs": len(done), "failed": len(reports) - len(done)}
    for metric in METRICS:
        row[f"{metric}_mean"], row[f"{metric}_std"] = _mean_std(
            r["metrics"].get(metric) for r in done
        )
    row["seconds_mean"], row["seconds_std"] = _mean_std(
        r.get("timing", {}).get("total") for r in done
    )
    return row


def summarize(tasks: Sequence[GridTask]) -> list[dict]:
    """One row per (model, regularizer) cell from the tasks' ``report.json`` files.

    A row holds ``model``, ``reg``, ``runs`` (finished), ``failed``, and ``METRIC_mean`` /
    ``METRIC_std`` over the seeds for each of :data:`~kinid.tools.grid_tasks.METRICS` and
    ``seconds``. When the tasks span several recordings, there is one row per recording and
    cell, with a leading ``recording``.
    """
    several = several_recordings(tasks)
    cells: dict[tuple, list[dict | None]] = {}
    for task in tasks:
        key = (task.recording, *task.cell) if several else task.cell
        cells.setdefault(key, []).append(read_report(task))
    names = ("recording", "model", "reg") if several else ("model", "reg")
    return [
        _cell_row(dict(zip(names, key, strict=True)), reports) for key, reports in cells.items()
    ]


def summarize_over_recordings(tasks: Sequence[GridTask]) -> list[dict]:
    """One row per (model, regularizer) cell over every recording of the grid.

    ``recordings`` counts the recordings with a finished run in the cell; ``runs`` and
    ``failed`` are totals; each ``METRIC_mean`` / ``METRIC_std`` is the mean and standard
    deviation of the recordings' means (each recording weighs the same, whatever its seeds).
    """
    per: dict[tuple[str, str], list[dict]] = {}
    for task_group in _by_recording(tasks).values():
        for row in summarize(task_group):
            per.setdefault((row["model"], row["reg"]), []).append(row)
    rows = []
    for (model, reg), cell in per.items():
        done = [r for r in cell if r["runs"]]
        row = {
            "model": model,
            "reg": reg,
            "recordings": len(done),
            "runs": sum(r["runs"] for r in cell),
            "failed": sum(r["failed"] for r in cell),
        }
        for name in (*METRICS, "seconds"):
            row[f"{name}_mean"], row[f"{name}_std"] = _mean_std(r[f"{name}_mean"] for r in done)
        rows.append(row)
    return rows


def _by_recording(tasks: Sequence[GridTask]) -> dict[str, list[GridTask]]:
    groups: dict[str, list[GridTask]] = {}
    for task in tasks:
        groups.setdefault(task.data, []).append(task)
    return groups


def markdown_table(rows: Sequence[dict], reference: dict | None = None) -> str:
    """The summary as a markdown table; ``reference`` maps ``(model, reg)`` to a paper value.

    Rows with a ``recording`` get a recording column first; rows of
    :func:`summarize_over_recordings` a ``recordings`` column (the count).
    """
    first = rows[0] if rows else {}
    header = ["model", "reg", "runs", "val_mse", "position RMSE (mm)", "rotation RMSE (deg)"]
    header.append("time (s)")
    if "recording" in first:
        header.insert(0, "recording")
    if "recordings" in first:
        header.insert(header.index("runs"), "recordings")
    if reference:
        header.insert(header.index("val_mse") + 1, "paper val_mse")
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        cells = {
            "recording": row.get("recording", ""),
            "model": row["model"],
            "reg": row["reg"],
            "recordings": f"{row.get('recordings', '')}",
            "runs": f"{row['runs']}" + (f" ({row['failed']} failed)" if row["failed"] else ""),
            "val_mse": f"{row['val_mse_mean']:.3g} ± {row['val_mse_std']:.2g}",
            "position RMSE (mm)": (
                f"{row['val_pos_rmse_mm_mean']:.2f} ± {row['val_pos_rmse_mm_std']:.2f}"
            ),
            "rotation RMSE (deg)": (
                f"{row['val_rot_rmse_deg_mean']:.2f} ± {row['val_rot_rmse_deg_std']:.2f}"
            ),
            "time (s)": f"{row['seconds_mean']:.0f}",
        }
        if reference:
            value = reference.get((row["model"], row["reg"]))
            cells["paper val_mse"] = "" if value is None else f"{value:.2g}"
        lines.append("| " + " | ".join(cells[name] for name in header) + " |")
    return "\n".join(lines) + "\n"


def csv_table(rows: Sequence[dict]) -> str:
    """Rows as CSV (one line per row, every key a column)."""
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return buffer.getvalue()


def failures(tasks: Sequence[GridTask]) -> list[dict]:
    """The failed runs: ``recording``, ``model``, ``reg``, ``seed``, ``type``, ``error``, ``out``.

    A run failed when its directory holds an ``error.json`` (and no finished report);
    ``recording`` is empty when the grid has one recording.
    """
    several = several_recordings(tasks)
    rows = []
    for task in tasks:
        failure = read_failure(task)
        if failure is None or read_report(task) is not None:
            continue
        rows.append(
            {
                "recording": task.recording if several else "",
                "model": task.label,
                "reg": task.reg,
                "seed": task.seed,
                "type": failure.get("type", ""),
                "error": failure["error"],
                "out": task.out,
            }
        )
    return rows


def failures_markdown(rows: Sequence[dict]) -> str:
    """A ``## Failures`` section listing each failed run and its error ('' when none)."""
    if not rows:
        return ""
    lines = [f"## Failures ({len(rows)})", ""]
    for row in rows:
        where = f"{row['recording']} " if row["recording"] else ""
        error = " ".join(row["error"].split())
        lines.append(f"- {where}{row['model']} {row['reg']} seed {row['seed']}: {error}")
    return "\n".join(lines) + "\n"
