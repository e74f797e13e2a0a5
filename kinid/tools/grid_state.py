"""What a grid's directories say about it: which runs finished, which failed, which grid it is.

A grid's ``--out`` holds ``grid.json`` (:data:`GRID_FILE`, every task), and each run directory
holds either a finished run (``report.json`` and :data:`TASK_FILE`, the task it ran, written
last) or a failure (:data:`ERROR_FILE`). :func:`plan_grid_dir` decides what a new command does
with an ``--out``: start it, finish the grid already there (only the runs without a finished,
matching run directory), or refuse it with a :class:`GridMismatchError` naming the difference;
:func:`open_grid_dir` then prepares the directory. Two commands started at once on an empty
``--out`` agree on it: ``grid.json`` is created exclusively, and the one that finds it made by
the other carries on in the same grid. A finished run's :data:`TASK_FILE` and a failure's
:data:`ERROR_FILE` name who ran it (``ran_by``, the grid command's ``host:pid``).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from kinid.atomic import OutputExistsError, atomic_write_text, current_umask, fsync_dir
from kinid.runs.layout import REPORT_FILE, check_output_dir
from kinid.tools.grid_claims import current_holder

if TYPE_CHECKING:
    from kinid.tools.grid_tasks import GridTask

__all__ = [
    "ERROR_FILE",
    "GRID_FILE",
    "TASK_FILE",
    "GridMismatchError",
    "GridPlan",
    "clear_run_markers",
    "is_finished",
    "mark_finished",
    "open_grid_dir",
    "plan_grid_dir",
    "ran_by",
    "read_failure",
    "task_dict",
    "write_failure",
]

GRID_FILE = "grid.json"
"""The grid's tasks, in ``--out``."""
TASK_FILE = "grid_task.json"
"""The task a finished run directory ran (written after ``report.json``)."""
ERROR_FILE = "error.json"
"""Why a run failed: ``error`` (one line), ``type``, and ``traceback`` for an unexpected one."""
RAN_BY = "ran_by"
"""The key of :data:`TASK_FILE` and :data:`ERROR_FILE` naming who ran the run (``host:pid``)."""


class GridMismatchError(OutputExistsError):
    """``--out`` holds another grid (or an unreadable ``grid.json``) and ``--force`` is not given.

    Attributes:
        path: The ``--out`` directory.
        difference: What differs between the grid there and the one asked for.
    """

    def __init__(self, path: str | Path, difference: str) -> None:
        self.path = Path(path)
        self.difference = difference
        super().__init__(
            f"--out {path}: directory is not empty and holds another grid ({difference}); "
            "rerun the command that started it to finish it, pass --force to start over, or "
            "choose another --out"
        )


@dataclass(frozen=True)
class GridPlan:
    """What a command does with its ``--out``.

    Attributes:
        fresh: The directory is (re)started: ``grid.json`` written (emptied first with
            ``force``).
        pending: The tasks to run (all of them when ``fresh``).
        finished: The tasks whose finished runs are kept.
        force: ``--force`` was given: a fresh directory is emptied first.
    """

    fresh: bool
    pending: list[GridTask]
    finished: list[GridTask]
    force: bool = False


def task_dict(task: GridTask) -> dict:
    """The task as plain JSON data (what ``grid.json`` and :data:`TASK_FILE` hold)."""
    return json.loads(json.dumps(asdict(task)))


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def is_finished(task: GridTask) -> bool:
    """Whether the task's directory holds a complete run of this very task."""
    out = Path(task.out)
    report = _read_json(out / REPORT_FILE)
    marker = _read_json(out / TASK_FILE)
    if isinstance(marker, dict):
        marker.pop(RAN_BY, None)
    return isinstance(report, dict) and "metrics" in report and marker == task_dict(task)


def mark_finished(task: GridTask, by: str | None = None) -> None:
    """Record in a finished run directory which task it ran (after its ``report.json``).

    ``by`` (the grid command that ran it, ``host:pid``) is kept under :data:`RAN_BY`.
    """
    body = {**task_dict(task), **({RAN_BY: by} if by else {})}
    atomic_write_text(Path(task.out) / TASK_FILE, json.dumps(body, indent=2) + "\n")


def ran_by(task: GridTask) -> str | None:
    """Who ran the task's finished or failed run (``host:pid``), when its marker says so."""
    for name in (TASK_FILE, ERROR_FILE):
        body = _read_json(Path(task.out) / name)
        if isinstance(body, dict) and isinstance(body.get(RAN_BY), str):
            return body[RAN_BY]
    return None


def clear_run_markers(task: GridTask) -> None:
    """Forget the task's previous outcome (its finished mark and error) before it runs again."""
    for name in (TASK_FILE, ERROR_FILE):
        (Path(task.out) / name).unlink(missing_ok=True)


def write_failure(
    task: GridTask, message: str, kind: str, details: str | None = None, by: str | None = None
) -> bool:
    """Write :data:`ERROR_FILE` in the task's directory (and remove a stale report).

    Best effort: returns False when the directory cannot be written (the caller still holds
    the error in its record). ``by``: who ran it (:data:`RAN_BY`).
    """
    out = Path(task.out)
    body = {"error": message, "type": kind}
    if details:
        body["traceback"] = details
    if by:
        body[RAN_BY] = by
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / REPORT_FILE).unlink(missing_ok=True)
        atomic_write_text(out / ERROR_FILE, json.dumps(body, indent=2) + "\n")
    except OSError:
        return False
    return True


def read_failure(task: GridTask) -> dict | None:
    """The task's :data:`ERROR_FILE` content, or None when it did not fail."""
    body = _read_json(Path(task.out) / ERROR_FILE)
    return body if isinstance(body, dict) and "error" in body else None


def plan_grid_dir(out: str | Path, tasks: Sequence[GridTask], force: bool) -> GridPlan:
    """Decide what to do with ``out`` for ``tasks`` (nothing is written yet).

    A missing or empty directory, or ``force``, starts afresh; a directory whose ``grid.json``
    holds these very tasks is finished (the tasks without a finished run directory are pending).

    Raises:
        OutputExistsError: ``out`` is a file, unwritable, or not empty without a ``grid.json``,
            or ``force`` would delete a task's model or recording (one inside ``out``), or the
            runs of another command running in it now.
        GridMismatchError: ``out`` holds another grid, or an unreadable ``grid.json``.
    """
    out = Path(out)
    grid_file = out / GRID_FILE
    if force or not out.is_dir() or _being_created(out) or not grid_file.exists():
        inputs = {path for t in tasks for path in (t.robot, t.data)}  # --force never deletes them
        check_output_dir(out, force, sorted(inputs))  # refuses a file, a foreign directory
        if force and out.is_dir():
            _refuse_live_claims(out)
        return GridPlan(fresh=True, pending=list(tasks), finished=[], force=force)
    old = _read_json(grid_file)
    if not isinstance(old, list):
        raise GridMismatchError(out, f"its {GRID_FILE} is unreadable")
    new = [task_dict(t) for t in tasks]
    if old != new:
        raise GridMismatchError(out, _difference(old, new))
    finished = [t for t in tasks if is_finished(t)]
    done = {id(t) for t in finished}
    return GridPlan(fresh=False, pending=[t for t in tasks if id(t) not in done], finished=finished)


def _refuse_live_claims(out: Path) -> None:
    """Refuse ``--force`` on a grid another command is running now (it would delete its runs)."""
    holders = []
    for path in out.rglob(".*.claim"):
        holder = current_holder(path.with_name(path.name[1 : -len(".claim")]))
        if holder is not None:
            holders.append(holder.label)
    if holders:
        raise OutputExistsError(
            f"--out {out} --force: another command is running this grid now "
            f"({', '.join(sorted(set(holders)))}); wait for it to finish, or stop it first"
        )


def _being_created(out: Path) -> bool:
    """Whether ``out`` is empty but for a ``grid.json`` another command is writing now."""
    return all(p.name.startswith(f".{GRID_FILE}.") for p in out.iterdir())


def open_grid_dir(out: str | Path, tasks: Sequence[GridTask], plan: GridPlan) -> None:
    """Prepare ``out`` as :func:`plan_grid_dir` decided: ``grid.json`` written when fresh.

    A fresh ``out`` is emptied only with ``--force`` (the plan's ``force``); otherwise it was
    empty, and ``grid.json`` is created exclusively: when another command, started at the same
    moment, created it first with the same tasks, this one carries on in that grid.

    Raises:
        GridMismatchError: The other command created another grid there.
    """
    out = Path(out)
    if not plan.fresh:
        return
    if plan.force and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps([task_dict(t) for t in tasks], indent=2) + "\n"
    if plan.force:
        atomic_write_text(out / GRID_FILE, text)
    elif not _create_exclusively(out / GRID_FILE, text):
        new = json.loads(text)
        for _ in range(20):  # without hard links, the other may be writing it still
            old = _read_json(out / GRID_FILE)
            if isinstance(old, list):
                break
            time.sleep(0.1)
        if old != new:
            difference = _difference(old, new) if isinstance(old, list) else "unreadable"
            raise GridMismatchError(out, f"another command just started it: {difference}")


def _create_exclusively(path: Path, text: str) -> bool:
    """Write ``path`` whole unless it exists (a hard link of a complete file); False if it did."""
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(name, 0o666 & ~current_umask())  # mkstemp made it 0600
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        try:
            os.link(name, path)
        except FileExistsError:
            return False
        except OSError:  # a file system without hard links: create it, then fill it
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            except FileExistsError:
                return False
            with os.fdopen(fd, "w", encoding="utf-8") as handle:
                handle.write(text)
        fsync_dir(path.parent)
        return True
    finally:
        os.unlink(name)


def _values(tasks: list, key: str) -> dict[str, set[str]]:
    """``key`` → the JSON texts of its values over ``tasks`` (a dict field: one entry per item)."""
    found: dict[str, set[str]] = {}
    for task in tasks:
        value = task.get(key) if isinstance(task, dict) else None
        if isinstance(value, dict):
            for name, item in value.items():
                found.setdefault(f"{key}.{name}", set()).add(json.dumps(item, sort_keys=True))
        else:
            found.setdefault(key, set()).add(json.dumps(value, sort_keys=True))
    return found


def _difference(old: list, new: list) -> str:
    """What differs between two grids, in a few words (``seed: 0, 1 there; 0, 1, 2 here``)."""
    parts = []
    if len(old) != len(new):
        parts.append(f"{len(old)} runs there, {len(new)} here")
    for key in ("recording", "data", "robot", "label", "reg", "seed", "config", "read", "out"):
        if key == "out" and parts:
            break  # the run directories follow from the rest
        there, here = _values(old, key), _values(new, key)
        for name in sorted(set(there) | set(here)):
            a, b = there.get(name, set()), here.get(name, set())
            if a != b:
                parts.append(f"{name}: {_short(a)} there; {_short(b)} here")
    if not parts:
        parts.append("the same runs in another order")
    return ", ".join(parts[:3]) + (f" and {len(parts) - 3} more differences" if parts[3:] else "")


def _short(values: set[str], most: int = 4) -> str:
    if not values:
        return "(none)"
    shown = sorted(values)
    text = ", ".join(v.strip('"') for v in shown[:most])
    return text + (f" (+{len(shown) - most} more)" if len(shown) > most else "")
