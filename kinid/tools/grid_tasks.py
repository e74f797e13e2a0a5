"""The tasks of a comparison grid: recordings × models × regularizers × seeds.

A grid is a list of :class:`GridTask` values, each a complete, picklable description of one
identification run; :func:`make_grid` builds it and :func:`run_task` runs one task in whatever
process an executor gives it (it seeds itself, so a task gives the same result everywhere).

With one recording the runs go to ``OUT/runs/MODEL-REG-SEED``; with several, to
``OUT/recordings/RECORDING/runs/MODEL-REG-SEED`` (see :func:`recording_labels` for the names).
"""

from __future__ import annotations

import glob
import json
import os
import traceback
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from kinid.errors import DataError, KinidError
from kinid.runs.layout import REPORT_FILE
from kinid.tools.grid_claims import Claim, current_holder, try_claim
from kinid.tools.grid_state import (
    clear_run_markers,
    is_finished,
    mark_finished,
    ran_by,
    read_failure,
    write_failure,
)

__all__ = [
    "METRICS",
    "RECORDINGS_DIR",
    "GridTask",
    "expand_recordings",
    "make_grid",
    "model_labels",
    "outcome_elsewhere",
    "recording_labels",
    "run_task",
    "task_config",
]

METRICS = ("val_mse", "val_pos_rmse_mm", "val_rot_rmse_deg", "train_mse")
"""The report metrics a grid tabulates (mean ± std per cell)."""
RECORDINGS_DIR = "recordings"
"""Folder of ``--out`` holding one folder per recording when the grid has several."""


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
        recording: The recording's label in tables (its file stem unless given).
    """

    robot: str
    data: str
    reg: str
    seed: int
    out: str
    label: str
    config: dict = field(default_factory=dict)
    read: dict = field(default_factory=dict)
    recording: str = ""

    @property
    def cell(self) -> tuple[str, str]:
        """The table cell this run belongs to: ``(model label, regularizer)``."""
        return self.label, self.reg


def model_labels(robots: Sequence[str | Path]) -> list[str]:
    """The grid's label of each model: its file stem, numbered when two stems are the same."""
    stems = [Path(r).stem for r in robots]
    if len(set(stems)) == len(stems):
        return stems
    return [f"{i}-{stem}" for i, stem in enumerate(stems)]


def recording_labels(paths: Sequence[str | Path]) -> list[str]:
    """The grid's label of each recording, unique and usable as a folder name.

    The file stem when the stems differ; otherwise the path below the recordings' common folder
    without the suffix, its parts joined by ``-`` (``subjectA/take1.npz`` and
    ``subjectB/take1.npz`` → ``subjectA-take1``, ``subjectB-take1``); numbered as a last resort.
    """
    resolved = [Path(p).resolve() for p in paths]
    stems = [p.stem for p in resolved]
    if len(set(stems)) == len(stems):
        return stems
    common = Path(os.path.commonpath([str(p.parent) for p in resolved]))
    labels = ["-".join(p.relative_to(common).with_suffix("").parts) for p in resolved]
    if len(set(labels)) == len(labels):
        return labels
    return [f"{i}-{stem}" for i, stem in enumerate(stems)]


def expand_recordings(patterns: Sequence[str | Path]) -> list[Path]:
    """The recording files of ``--data`` values: plain paths, and globs expanded (sorted).

    A pattern with ``*``, ``?`` or ``[`` is a glob (``**`` matches folders at any depth) unless a
    file has that very name; a file named twice counts once.

    Raises:
        DataError: A glob matches nothing, or a plain path does not exist.
    """
    found: list[Path] = []
    for pattern in patterns:
        text = str(pattern)
        if glob.has_magic(text) and not Path(text).expanduser().exists():
            matches = sorted(glob.glob(os.path.expanduser(text), recursive=True))
            if not matches:
                raise DataError("no file matches this --data pattern", path=text)
            found.extend(Path(m) for m in matches)
        else:
            path = Path(text).expanduser()
            if not path.exists():
                raise DataError("no such recording (--data)", path=text)
            found.append(path)
    unique: dict[Path, Path] = {}
    for path in found:
        unique.setdefault(path.resolve(), path)
    return list(unique.values())


def make_grid(
    robots: Sequence[str | Path],
    data: str | Path | Sequence[str | Path],
    regs: Sequence[str],
    seeds: int | Sequence[int],
    out: str | Path,
    *,
    labels: Sequence[str] | None = None,
    data_labels: Sequence[str] | None = None,
    config: dict | None = None,
    read: dict | None = None,
) -> list[GridTask]:
    """Every (recording, model, regularizer, seed) combination as a task writing under ``out``.

    Args:
        robots: Model files (one grid row per model).
        data: One recording file or several.
        regs: Regularizer names.
        seeds: A count (seeds ``0..N-1``) or the seeds.
        out: The grid's output directory.
        labels: The models' labels (default :func:`model_labels`).
        data_labels: The recordings' labels (default :func:`recording_labels`).
        config: Extra configuration of every run.
        read: Keyword arguments of :func:`kinid.read_recording` for every recording.

    Raises:
        ValueError: Labels that are not unique, or not one per model / recording.
        ConfigError: ``config`` is not a valid configuration (:func:`task_config`).
    """
    paths = [data] if isinstance(data, str | Path) else list(data)
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    labels = list(labels) if labels else [Path(r).stem for r in robots]
    names = list(data_labels) if data_labels else recording_labels(paths)
    for kind, given, count in (("model", labels, len(robots)), ("recording", names, len(paths))):
        if len(set(given)) != len(given) or len(given) != count:
            raise ValueError(f"{kind} labels must be unique, one per {kind}; got {given}")
    root = Path(out).resolve()
    tasks = [
        GridTask(
            robot=str(Path(robot).resolve()),
            data=str(Path(path).resolve()),
            reg=reg,
            seed=seed,
            out=str(_runs_dir(root, name, several=len(paths) > 1) / f"{label}-{reg}-{seed}"),
            label=label,
            config=dict(config or {}),
            read=dict(read or {}),
            recording=name,
        )
        for path, name in zip(paths, names, strict=True)
        for robot, label in zip(robots, labels, strict=True)
        for reg in regs
        for seed in seed_list
    ]
    for task in tasks:
        task_config(task)  # a bad option fails here, not in every worker
    return tasks


def _runs_dir(root: Path, recording: str, several: bool) -> Path:
    return root / RECORDINGS_DIR / recording / "runs" if several else root / "runs"


def task_config(task: GridTask):
    """The :class:`kinid.identify.config.IdentifyConfig` of a task (its ``config``, reg, seed).

    Raises:
        ConfigError: An unknown option, a value of the wrong type or out of range.
    """
    from kinid.identify.config import IdentifyConfig

    return IdentifyConfig.from_options({**task.config, "reg": task.reg, "seed": task.seed})


def outcome_elsewhere(task: GridTask, before: dict | None = None) -> dict | None:
    """The record of a run another process finished or failed since the grid was planned.

    Args:
        task: The task.
        before: Its failure when the grid was planned (:func:`kinid.tools.grid_state.read_failure`;
            None when it had none): a failure that differs from it is another process's.

    Returns:
        None when the run still has to run; otherwise a record as :func:`run_task` gives, with
        ``elsewhere`` (who ran it, ``host:pid``).
    """
    record: dict = {"task": asdict(task)}
    if is_finished(task):
        try:
            report = json.loads((Path(task.out) / REPORT_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None  # replaced in between: ask again
        metrics = report.get("metrics") or {}
        record["metrics"] = {k: metrics.get(k) for k in METRICS}
        record["seconds"] = (report.get("timing") or {}).get("total")
    else:
        failure = read_failure(task)
        if failure is None or failure == before:
            return None
        record.update(error=failure["error"], error_type=failure.get("type", "Error"))
    record["elsewhere"] = ran_by(task) or "another process"
    return record


def run_task(task: GridTask, *, before: dict | None = None, by: str | None = None) -> dict:
    """Run one task and write its output directory; returns a short result record.

    The record holds ``task`` (the task as a dict) and either ``metrics`` and ``seconds``, or
    ``error`` (one line) and ``error_type``. Errors are not raised: a kinid error and an
    unexpected exception alike fail this task only, and are written to the run directory too
    (:func:`kinid.tools.grid_state.write_failure`). A finished run is marked with its task
    (:func:`kinid.tools.grid_state.mark_finished`), which is how a rerun knows to skip it.

    The run directory is claimed first (:func:`kinid.tools.grid_claims.try_claim`) and the
    claim heartbeated while the task runs. When another process holds it, nothing is run and
    the record holds ``held`` (the holder, ``host:pid``); when another process finished or
    failed it since the grid was planned, the record is that outcome's
    (:func:`outcome_elsewhere`). A claim taken over from a process that is gone adds
    ``took_over`` (its ``host:pid``).

    Args:
        task: The task.
        before: Its failure when the grid was planned (see :func:`outcome_elsewhere`).
        by: The grid command this runs for, ``host:pid`` (default: this process).
    """
    try:
        claim = try_claim(task.out, by=by)
    except (KinidError, OSError) as exc:  # an unwritable --out, a bad KINID_GRID_LEASE_S
        error = str(exc) if isinstance(exc, KinidError) else f"{type(exc).__name__}: {exc}"
        write_failure(task, error, type(exc).__name__, by=by)
        return {"task": asdict(task), "error": error, "error_type": type(exc).__name__}
    if not isinstance(claim, Claim):
        return {"task": asdict(task), "held": claim.label}
    with claim:
        elsewhere = outcome_elsewhere(task, before)
        if elsewhere is not None:
            return elsewhere
        record = _run_claimed(task, claim)
        if claim.took_over is not None and "held" not in record:
            record["took_over"] = claim.took_over.label
        return record


def _run_claimed(task: GridTask, claim: Claim) -> dict:
    """Run a task whose run directory this process holds."""
    import torch

    from kinid.identify.run import identify
    from kinid.model.load import load_robot
    from kinid.recording.io import read_recording
    from kinid.runs.outputs import write_run

    torch.set_num_threads(1)
    record: dict = {"task": asdict(task)}
    clear_run_markers(task)
    try:
        config = task_config(task)
        recording = read_recording(task.data, **task.read)
        run = identify(load_robot(task.robot), recording, config)
        if not claim.held():  # its heartbeat lapsed and another process took it over
            return {"task": record["task"], "held": _holder_label(task)}
        write_run(run, task.out, force=True)
        mark_finished(task, by=claim.label)
        record["metrics"] = {k: run.report["metrics"].get(k) for k in METRICS}
        record["seconds"] = run.timing["total"]
    except KinidError as exc:
        record.update(error=str(exc), error_type=type(exc).__name__)
        write_failure(task, record["error"], record["error_type"], by=claim.label)
    except Exception as exc:  # a bug in a task fails that task, not the grid
        record.update(error=f"{type(exc).__name__}: {exc}", error_type=type(exc).__name__)
        write_failure(
            task, record["error"], record["error_type"], traceback.format_exc(), by=claim.label
        )
    return record


def _holder_label(task: GridTask) -> str:
    holder = current_holder(task.out)
    return holder.label if holder is not None else "another process"
