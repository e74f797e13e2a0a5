"""Writing an identification run's output directory, all at once or not at all.

:func:`write_run` builds every file in a hidden staging directory next to the target and renames
it into place at the end, so a crash or Ctrl-C never leaves a half-written output directory. A
run that checkpoints into its output directory (:mod:`kinid.runs.checkpoint`) is finished in place:
the files are built in a hidden staging directory inside it, renamed in one by one with
``report.json`` last, and the checkpoint is removed; until ``report.json`` is there, the
directory is a resumable interrupted run.
Files: ``report.json``, ``identified.urdf``, ``identified.xml``, ``angles.csv``, ``history.csv``,
``training.png`` and ``axes.png`` (the joint axes drawn on the bodies, initial vs identified).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from kinid.atomic import OutputExistsError
from kinid.errors import ExportError
from kinid.identify.run import IdentifyRun

__all__ = [
    "check_output_dir",
    "write_run",
    "next_run_dir",
    "replace_dir_atomically",
    "OUTPUT_FILES",
]

OUTPUT_FILES = (
    "report.json",
    "identified.urdf",
    "identified.xml",
    "angles.csv",
    "history.csv",
    "training.png",
    "axes.png",
)


def next_run_dir(data_path: str | Path, root: str | Path = "kinid-runs") -> Path:
    """``<root>/<data stem>-NNN`` with the first free number (the default ``--out``)."""
    root = Path(root)
    stem = Path(data_path).stem
    for number in range(1, 10000):
        candidate = root / f"{stem}-{number:03d}"
        if not candidate.exists():
            return candidate
    raise OutputExistsError(f"{root}: no free run directory name for {stem!r}")


def check_output_dir(path: str | Path, force: bool) -> None:
    """Refuse an output path that is a file, or a non-empty directory unless ``force``.

    Raises:
        OutputExistsError: The path is unusable (an interrupted run in it: the message says how
            to resume it).
    """
    from kinid.runs.checkpoint import CHECKPOINT_FILE, resume_command

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputExistsError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not force:
        if (path / CHECKPOINT_FILE).is_file() and not (path / "report.json").exists():
            raise OutputExistsError(
                f"--out {path}: holds an interrupted run; continue it with "
                f"`{resume_command(path)}`, or pass --force to start over"
            )
        raise OutputExistsError(f"--out {path}: directory exists and is not empty; pass --force")
    parent = path.resolve().parent
    if parent.exists() and not os.access(parent, os.W_OK):
        raise OutputExistsError(f"--out {path}: cannot write in {parent}")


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


def write_run(run: IdentifyRun, out_dir: str | Path, force: bool = False) -> list[str]:
    """Write the run's files into ``out_dir`` atomically.

    Args:
        run: A finished run.
        out_dir: Target directory (created; parents too). When it is the directory the run
            checkpointed into, the files replace the checkpoint there (``force`` is not needed).
        force: Replace an existing non-empty directory.

    Returns:
        Warnings (a model format the identified model cannot be written in).

    Raises:
        OutputExistsError: ``out_dir`` is a file, or a non-empty directory without ``force``.
    """
    from kinid.tools.plotting import plot_axes_3d, plot_training

    out_dir = Path(out_dir)
    checkpoint = getattr(run, "checkpoint", None)
    in_place = checkpoint is not None and checkpoint.owns(out_dir)
    if not in_place:
        check_output_dir(out_dir, force)
    warnings: list[str] = []

    def write(staging: Path) -> None:
        report = dict(run.report)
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
        (staging / "angles.csv").write_text(angles_csv(run), encoding="utf-8")
        (staging / "history.csv").write_text(history_csv(run), encoding="utf-8")
        plot_training(run, staging / "training.png")
        if run.initial is not None:
            plot_axes_3d(run.initial, run.model, staging / "axes.png")
        text = json.dumps(_json_safe(report), indent=2, allow_nan=False)
        (staging / "report.json").write_text(text + "\n", encoding="utf-8")

    if in_place:
        _finish_in_place(out_dir, write)
        checkpoint.remove_files()
    else:
        replace_dir_atomically(out_dir, write)
    return warnings


def _finish_in_place(out_dir: Path, fill) -> None:
    """Fill a staging directory inside ``out_dir``, then rename its files into ``out_dir``.

    Every file is fsynced before the renames; ``report.json`` is renamed last, so a directory
    with a ``report.json`` holds every output file.
    """
    staging = Path(tempfile.mkdtemp(prefix=".final.", suffix=".tmp", dir=out_dir))
    try:
        fill(staging)
        names = sorted(p.name for p in staging.iterdir())
        for name in names:
            with open(staging / name, "rb") as handle:
                os.fsync(handle.fileno())
        names.sort(key=lambda name: name == "report.json")
        for name in names:
            os.replace(staging / name, out_dir / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def replace_dir_atomically(out_dir: str | Path, fill) -> None:
    """Fill a staging directory with ``fill(staging)``, then rename it to ``out_dir``.

    An existing ``out_dir`` is replaced as a whole (the caller checked ``--force``); on any
    error, or Ctrl-C, the staging directory is removed and ``out_dir`` is left as it was.
    """
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".tmp", dir=out_dir.parent))
    try:
        fill(staging)
        old = None
        if out_dir.exists():
            old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
            os.replace(out_dir, old)
        os.replace(staging, out_dir)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
