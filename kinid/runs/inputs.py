"""What started a run: the model and data files it read, with their digests (``run.json``).

``kinid identify`` records its inputs (paths as given and absolute, the reading options, the
SHA-256 of both files) in the checkpoint's ``run.json``; :func:`read_inputs` reads the same files
again to resume, refusing files that changed since.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from kinid.model.kinematic_model import KinematicModel
from kinid.model.load import load_robot
from kinid.recording.io import read_recording
from kinid.recording.recording import Recording
from kinid.runs.layout import CheckpointError

__all__ = ["file_digest", "read_inputs"]


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_inputs(inputs: dict, *, check: bool = True) -> tuple[KinematicModel, Recording]:
    """Load the model and read the recording that ``inputs`` (``run.json``'s) name.

    Args:
        inputs: ``robot``, ``data`` (paths as given and ``*_abs``), ``format``,
            ``allow_pickle``, ``units``, ``mapping`` and, with ``check``, ``digests``.
        check: Refuse files whose SHA-256 differs from ``inputs["digests"]``.

    Raises:
        CheckpointError: A file changed since the run started.
        KinidError: The file cannot be read (as for a new run).
    """
    paths = {}
    for key in ("robot", "data"):
        given = Path(inputs[key])
        absolute = Path(inputs.get(f"{key}_abs", given))
        paths[key] = given if given.resolve() == absolute else absolute
    model = load_robot(paths["robot"])
    recording = read_recording(
        paths["data"],
        format=inputs.get("format"),
        allow_pickle=bool(inputs.get("allow_pickle", False)),
        units=inputs.get("units"),
        mapping=inputs.get("mapping") or None,
    )
    if check:
        for key, path in paths.items():
            expected = inputs.get("digests", {}).get(key)
            if expected is not None and file_digest(path) != expected:
                raise CheckpointError(
                    f"the {'model' if key == 'robot' else 'data'} file {path} changed since the "
                    "run started (its SHA-256 differs); a resumed run would not match. Start a "
                    "new run",
                    path=inputs.get("directory", path),
                )
    return model, recording
