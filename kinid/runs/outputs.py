"""Writing an identification run's output directory, all at once or not at all.

:func:`write_run` builds every file in a hidden staging directory next to the target and renames
it into place at the end, so a crash or Ctrl-C never leaves a half-written output directory. A
run that checkpoints into its output directory (:mod:`kinid.runs.checkpoint`) is finished in place:
the files are built in a hidden staging directory inside it, renamed in one by one with
``report.json`` last, and the checkpoint is removed; until ``report.json`` is there, the
directory is a resumable interrupted run.
Files: ``report.json``, ``identified.urdf``, ``identified.xml``, ``angles.csv``, ``history.csv``,
``training.png``, ``axes.png`` (the joint axes drawn on the bodies, initial vs identified) and
``report.html`` (all of it in one page with the 3D scene, :mod:`kinid.view.report`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from kinid.atomic import (
    OutputExistsError,
    atomic_write_text,
    fill_dir_in_place,
    replace_dir_atomically,
)
from kinid.errors import ExportError
from kinid.identify.run import IdentifyRun
from kinid.runs.layout import REPORT_FILE, check_output_dir
from kinid.tools.figure_worker import FigureWorker
from kinid.tools.plotting import plot_axes_3d, plot_training

__all__ = ["OUTPUT_FILES", "angles_csv", "history_csv", "next_run_dir", "write_run"]

OUTPUT_FILES = (
    REPORT_FILE,
    "identified.urdf",
    "identified.xml",
    "angles.csv",
    "history.csv",
    "training.png",
    "axes.png",
    "report.html",
)
"""The files :func:`write_run` writes."""


def next_run_dir(data_path: str | Path, root: str | Path = "kinid-runs") -> Path:
    """``<root>/<data stem>-NNN`` with the first free number (the default ``--out``).

    The stem of a ROS 2 bag directory is its name without a suffix (``cal.bag/`` → ``cal``; for
    ``.``, the current directory's).
    """
    root = Path(root)
    stem = Path(data_path).stem or Path(data_path).resolve().stem
    for number in range(1, 10000):
        candidate = root / f"{stem}-{number:03d}"
        if not candidate.exists():
            return candidate
    raise OutputExistsError(f"{root}: no free run directory name for {stem!r}")


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    return value


def _csv_text(header: list[str], rows) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def angles_csv(run: IdentifyRun) -> str:
    """``angles.csv``: ``time`` (when known) then one column per joint coordinate."""
    angles = run.angles
    assert angles is not None
    time = run.recording.time
    header = (["time"] if time is not None else []) + list(run.model.joint_names)
    rows = []
    for frame, values in enumerate(angles):
        cells = ["" if not np.isfinite(v) else repr(float(v)) for v in values]
        rows.append(([repr(float(time[frame]))] if time is not None else []) + cells)
    return _csv_text(header, rows)


def history_csv(run: IdentifyRun) -> str:
    """``history.csv``: one row per evaluation, warm-up first (``stage`` column)."""
    fields = None
    rows = []
    for stage, outcome in (("warm-up", run.warmup), ("autoencoder", run.outcome)):
        for row in outcome.history:
            data = row.as_dict()
            fields = fields or list(data)
            rows.append([stage, *[repr(v) if isinstance(v, float) else v for v in data.values()]])
    return _csv_text(["stage", *(fields or [])], rows)


def write_run(
    run: IdentifyRun,
    out_dir: str | Path,
    force: bool = False,
    figures: FigureWorker | None = None,
) -> list[str]:
    """Write the run's files into ``out_dir`` atomically.

    Args:
        run: A finished run.
        out_dir: Target directory (created; parents too). When it is the directory the run
            checkpointed into, the files replace the checkpoint there (``force`` is not needed).
        force: Replace an existing non-empty directory.
        figures: The drawing process to draw the figures in (None: this process).

    Returns:
        Warnings (a model format the identified model cannot be written in).

    Raises:
        OutputExistsError: ``out_dir`` is a file, or a non-empty directory without ``force``.
    """
    out_dir = Path(out_dir)
    checkpoint = run.checkpoint
    in_place = checkpoint is not None and checkpoint.owns(out_dir)
    if not in_place:
        check_output_dir(out_dir, force)
    warnings: list[str] = []

    def write(staging: Path) -> None:
        report = dict(run.report)
        # submitted first: a worker draws them while the rest is written
        plot_training(run, staging / "training.png", worker=figures)
        if run.initial is not None:
            plot_axes_3d(
                run.initial,
                run.model,
                staging / "axes.png",
                worker=figures,
                joints=report.get("joints"),
            )
        exports = {}
        writers = (("identified.urdf", run.model.to_urdf), ("identified.xml", run.model.to_mjcf))
        for name, writer in writers:
            try:
                writer(staging / name)
                exports[name] = "written"
            except ExportError as exc:
                exports[name] = f"not written: {exc}"
                warnings.append(f"{name} not written: {exc}")
        report["exports"] = exports
        atomic_write_text(staging / "angles.csv", angles_csv(run))
        atomic_write_text(staging / "history.csv", history_csv(run))
        if figures is not None:
            figures.finish()
        warnings.extend(_report_html(run, staging, report))
        text = json.dumps(_json_safe(report), indent=2, allow_nan=False)
        atomic_write_text(staging / REPORT_FILE, text + "\n")

    if in_place:
        _finish_in_place(out_dir, write)
        checkpoint.remove_files()
    else:
        replace_dir_atomically(out_dir, write)
    return warnings


def _report_html(run: IdentifyRun, staging: Path, report: dict) -> list[str]:
    """Write ``report.html`` (:mod:`kinid.view.report`); a failure is a warning, not a lost run."""
    from kinid.view.report import write_run_html

    try:
        write_run_html(run, staging, report)
    except Exception as exc:  # noqa: BLE001 - the run's other files are what matters
        return [f"report.html not written: {type(exc).__name__}: {exc}"]
    return []


def _finish_in_place(out_dir: Path, fill) -> None:
    """Fill the run's checkpoint directory with its outputs, file by file, report.json last."""
    fill_dir_in_place(out_dir, fill)
