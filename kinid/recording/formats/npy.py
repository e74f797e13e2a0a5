"""The ``npy`` recording format: a pickled dict of pose arrays (read-only).

A pickled dict of the arrays of the ``npz`` layout (:mod:`kinid.recording.formats.npz`), as
written by ``np.save(path, {"body": poses, ...})`` (the reference implementation's format);
``time`` and ``units`` keys are read as for ``npz``. Unpickling can in general run arbitrary
code, so it is read only with ``allow_pickle=True`` (the CLI's ``--allow-pickle``); pass it only
for files you trust. kinid unpickles it with
:func:`kinid.recording.formats.npy_pickle.read_npy_dict`, which knows only NumPy's array helpers
and rebuilds each array after checking its shape, type and size, so a damaged or hostile file is
refused (DataError) instead of running code or crashing the interpreter.
"""

from __future__ import annotations

from pathlib import Path

from kinid.errors import DataError
from kinid.recording.formats.npy_pickle import read_npy_dict
from kinid.recording.formats.npz import ZIP_SIGNATURES, recording_from_arrays
from kinid.recording.limits import read_bounded
from kinid.recording.recording import Recording

__all__ = ["read_npy"]


def read_npy(path: Path, *, allow_pickle: bool = False, units: str | None = None) -> Recording:
    """Read an ``npy`` recording: a pickled dict of arrays, only if pickles are allowed.

    Args:
        path: The ``.npy`` file.
        allow_pickle: Must be True (the file is a pickle; see the module docstring).
        units: ``m``, ``cm`` or ``mm``, overriding the dict's ``units`` key.

    Raises:
        DataError: Pickles are not allowed, the file is an npz archive, or it is damaged,
            refused by the restricted unpickler, or holds unusable content. ``OSError`` passes
            through.
    """
    if not allow_pickle:
        raise DataError(
            "an .npy recording is a pickled dict, and unpickling can run arbitrary code; if you "
            "trust the file pass --allow-pickle (allow_pickle=True), or convert it to .npz",
            path=path,
        )
    data = read_bounded(path)
    if data[:4] in ZIP_SIGNATURES:
        raise DataError("is an npz archive, not .npy; pass format='npz'", path=path)
    return recording_from_arrays(read_npy_dict(data, path), path, units, {})
