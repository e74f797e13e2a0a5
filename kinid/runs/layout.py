"""The files of a run directory, and what they say about the run.

A finished ``kinid identify`` run directory holds the outputs of
:func:`kinid.runs.outputs.write_run`, ``report.json`` (:data:`REPORT_FILE`) written last; an
unfinished one holds :data:`CHECKPOINT_FILE` and :data:`INPUTS_FILE` (:mod:`kinid.runs.checkpoint`),
read back by :func:`read_unfinished_run` (or a :class:`CheckpointError` saying why not), and is
resumed with :func:`resume_command`. :func:`check_output_dir` refuses a directory a new run must
not write into.
"""

from __future__ import annotations

import json
import os
import shlex
from collections.abc import Iterable
from pathlib import Path

import torch

from kinid.atomic import OutputExistsError
from kinid.errors import KinidError

__all__ = [
    "CHECKPOINT_FILE",
    "INPUTS_FILE",
    "REPORT_FILE",
    "CheckpointError",
    "check_output_dir",
    "is_interrupted_run",
    "read_unfinished_run",
    "resume_command",
]

CHECKPOINT_FILE = "checkpoint.pt"
"""The saved state of an unfinished run."""
INPUTS_FILE = "run.json"
"""What started an unfinished run."""
REPORT_FILE = "report.json"
"""The report; written last, so a directory with one is a finished run."""


class CheckpointError(KinidError):
    """A run directory cannot be resumed (or a checkpoint cannot be written).

    Attributes:
        path: The run directory (or file) at fault.
        reason: What is wrong, without the path.
    """

    def __init__(self, reason: str, *, path: str | Path) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def resume_command(directory: str | Path) -> str:
    """The shell command that continues the run in ``directory``."""
    return f"kinid identify --resume {shlex.quote(str(directory))}"


def is_interrupted_run(directory: str | Path) -> bool:
    """Whether ``directory`` holds an unfinished run's checkpoint (and no report)."""
    directory = Path(directory)
    return (directory / CHECKPOINT_FILE).is_file() and not (directory / REPORT_FILE).exists()


def check_output_dir(path: str | Path, force: bool, inputs: Iterable[str | Path] = ()) -> None:
    """Refuse an output path that is a file, or a non-empty directory unless ``force``.

    Args:
        path: The output directory.
        force: Whether an existing non-empty directory may be replaced.
        inputs: The run's inputs: ``force`` never replaces one, nor a directory holding one.

    Raises:
        OutputExistsError: The path is unusable (an interrupted run in it: the message says how
            to resume it; a file where a folder of it should be; the run's own inputs in it).
    """
    path = Path(path)
    for above in [path, *path.parents]:
        if above.exists() and not above.is_dir():
            where = "exists and is not a directory" if above == path else f"{above} is a file"
            raise OutputExistsError(f"--out {path}: {where}")
    if force and path.is_dir():
        target = path.resolve()
        resolved = {str(p): Path(p).resolve() for p in inputs if p}
        # an input below --out, or --out itself (a ROS 2 bag is a directory)
        inside = [p for p, r in resolved.items() if target == r or target in r.parents]
        if inside:
            raise OutputExistsError(
                f"--out {path} --force would delete the run's own input(s) "
                f"{', '.join(inside)}; write the run elsewhere"
            )
    if path.is_dir() and any(path.iterdir()) and not force:
        if is_interrupted_run(path):
            raise OutputExistsError(
                f"--out {path}: holds an interrupted run; continue it with "
                f"`{resume_command(path)}`, or pass --force to start over"
            )
        raise OutputExistsError(f"--out {path}: directory exists and is not empty; pass --force")
    parent = path.resolve().parent
    if parent.exists() and not os.access(parent, os.W_OK):
        raise OutputExistsError(f"--out {path}: cannot write in {parent}")


def read_unfinished_run(directory: str | Path, version: int) -> tuple[dict, dict]:
    """``run.json`` (parsed) and ``checkpoint.pt`` (the state) of an unfinished run.

    Args:
        directory: The run directory.
        version: The checkpoint format the state must have.

    Raises:
        CheckpointError: No such directory, a finished run, a file missing, an unreadable file
            or another format.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise CheckpointError("no such run directory to resume", path=directory)
    if (directory / REPORT_FILE).exists():
        raise CheckpointError(
            f"the run is finished ({REPORT_FILE} is written); nothing to resume", path=directory
        )
    checkpoint, inputs = directory / CHECKPOINT_FILE, directory / INPUTS_FILE
    if not checkpoint.is_file() or not inputs.is_file():
        missing = CHECKPOINT_FILE if not checkpoint.is_file() else INPUTS_FILE
        raise CheckpointError(
            f"no {missing}: not an interrupted kinid identify run (it is written after the "
            "prepare stage), nothing to resume",
            path=directory,
        )
    try:
        meta = json.loads(inputs.read_text(encoding="utf-8"))
        state = torch.load(checkpoint, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or foreign files: say which, in one line
        raise CheckpointError(
            f"cannot read the checkpoint ({CHECKPOINT_FILE} or {INPUTS_FILE}: "
            f"{type(exc).__name__}); it is damaged, was not written by kinid, or was written by "
            f"a kinid older than checkpoint format {version} (format 1 held pickled objects this "
            "kinid does not load): start the run again without --resume",
            path=directory,
        ) from exc
    if not isinstance(state, dict) or state.get("format") != version:
        found = state.get("format") if isinstance(state, dict) else None
        if not isinstance(found, int):
            raise CheckpointError(
                f"{CHECKPOINT_FILE} is not a kinid checkpoint of format {version}", path=directory
            )
        wrote = state.get("versions") or {}
        by = ", ".join(f"{k} {v}" for k, v in wrote.items() if k in ("kinid", "torch"))
        raise CheckpointError(
            f"{CHECKPOINT_FILE} is checkpoint format {found}"
            + (f", written by {by}" if by else "")
            + f"; this kinid resumes format {version} only: start the run again without --resume",
            path=directory,
        )
    return meta, state
