"""The ``npz`` recording format: a NumPy archive of pose arrays.

A NumPy archive (``np.savez``) with one ``(frames, 4, 4)`` array per body, keyed by the body
name: homogeneous world poses, NaN in a frame where the body was not tracked. Two keys are
reserved (:data:`RESERVED_KEYS`): ``time``, an optional ``(frames,)`` array of time stamps in
seconds, and ``units``, an optional 0-d string array with the length unit of the positions
(``np.array("mm")``; ``m``, ``cm`` or ``mm``, default ``m``). It is always loaded with
``allow_pickle=False``.

Robot calibrations add two kinds of entry:

- a ``(frames, 3)`` array under a body's name: a body measured by position only (a laser
  tracker's reflector), in the same unit as the poses, NaN where missing;
- ``joint:<coordinate>``, a ``(frames,)`` array: the robot's reading of that joint coordinate
  (the model's coordinate names; radians or metres, not scaled by ``units``), NaN where missing.

:func:`recording_from_arrays` builds a recording from such a key → array mapping; the ``npy``
format (:mod:`kinid.recording.formats.npy`) shares it.
"""

from __future__ import annotations

import struct
import sys
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import BinaryIO

import numpy as np

from kinid.atomic import atomic_write
from kinid.errors import DataError
from kinid.recording.limits import check_npz
from kinid.recording.recording import Recording

__all__ = [
    "RESERVED_KEYS",
    "JOINT_PREFIX",
    "CORRUPT_ARCHIVE_ERRORS",
    "ZIP_SIGNATURES",
    "recording_from_arrays",
    "read_npz",
    "write_npz",
]

RESERVED_KEYS = ("time", "units")
"""Keys of an npz/npy recording that are not bodies."""
JOINT_PREFIX = "joint:"
"""Prefix of the key of a joint reading (``joint:elbow``)."""

ZIP_SIGNATURES = (b"PK\x03\x04", b"PK\x05\x06")
"""The first four bytes of a zip archive (an ``.npz``): a local file header, an empty archive."""

CORRUPT_ARCHIVE_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    EOFError,
    ValueError,
    TypeError,
    KeyError,
    SyntaxError,
    MemoryError,
    OverflowError,
    RuntimeError,
    NotImplementedError,
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
)
"""What ``np.load`` / zipfile / zlib raise on a damaged ``.npz`` (a header claiming a huge array
gives MemoryError; a bad header TypeError/ValueError/SyntaxError; a bad archive the rest)."""


def recording_from_arrays(
    arrays: Mapping[str, object], path: Path, units: str | None, meta: dict
) -> Recording:
    """Build a recording from a key → array mapping of the npz/npy layout.

    Args:
        arrays: Body name → ``(frames, 4, 4)`` poses, plus the optional ``time`` and ``units``.
        path: The file, for messages.
        units: The caller's unit, overriding the ``units`` key.
        meta: Facts to keep in :attr:`Recording.meta`.

    Raises:
        DataError: An entry that is not an array of numbers of the right shape, a bad ``units``
            or ``time`` entry, or anything :meth:`Recording.from_arrays` refuses.
    """
    poses: dict[str, np.ndarray] = {}
    points: dict[str, np.ndarray] = {}
    joints: dict[str, np.ndarray] = {}
    time = None
    file_units = "m"
    for key, value in arrays.items():
        key = str(key)
        try:
            array = np.asarray(value)
        except (TypeError, ValueError, OverflowError) as exc:  # ragged lists, odd objects
            raise DataError(
                f"entry {key!r} is not an array ({type(exc).__name__}: {exc})",
                path=path,
                body=None if key in RESERVED_KEYS else key,
            ) from exc
        if key == "units":
            if array.shape != () or array.dtype.kind not in "US":
                raise DataError(
                    "key 'units' must be a 0-d string array such as np.array('mm'); got "
                    f"{array.dtype} of shape {array.shape}",
                    path=path,
                )
            if array.dtype.kind == "U":
                codes = array.astype(array.dtype.newbyteorder("=")).reshape(-1).view(np.uint32)
                if (codes > sys.maxunicode).any():  # a damaged file; Python cannot hold it
                    raise DataError("key 'units' holds invalid text (not Unicode)", path=path)
            item = array.item()
            file_units = item.decode(errors="replace") if isinstance(item, bytes) else str(item)
            continue
        joint = key.removeprefix(JOINT_PREFIX) if key.startswith(JOINT_PREFIX) else None
        if array.dtype.kind not in "iuf":
            raise DataError(
                f"array {key!r} holds {array.dtype} values; expected numbers",
                path=path,
                body=None if key == "time" or joint is not None else key,
                joint=joint,
            )
        if key == "time":
            if array.ndim != 1:
                raise DataError(
                    f"key 'time' must be a (frames,) array; got shape {array.shape}", path=path
                )
            time = array
            continue
        if joint is not None:
            if not joint:
                raise DataError(
                    f"key {key!r} names no joint coordinate (joint:<coordinate>)", path=path
                )
            if array.ndim != 1:
                raise DataError(
                    f"joint reading {key!r} must be a (frames,) array; got shape {array.shape}",
                    path=path,
                    joint=key.removeprefix(JOINT_PREFIX),
                )
            joints[key.removeprefix(JOINT_PREFIX)] = array
            continue
        if array.ndim == 2 and array.shape[1] == 3:
            points[key] = array
            continue
        if array.ndim != 3 or array.shape[1:] != (4, 4):
            raise DataError(
                f"array {key!r} has shape {array.shape}; a body's poses must be (frames, 4, 4) "
                "or, measured by position only, (frames, 3) (the reserved keys are 'time' "
                "(frames,), 'units' and 'joint:<name>' (frames,))",
                path=path,
                body=key,
            )
        poses[key] = array
    return Recording.from_arrays(
        poses,
        time,
        source=path,
        units=units or file_units.strip().lower(),
        meta=meta,
        points=points,
        joints=joints,
    )


def read_npz(path: Path, *, allow_pickle: bool = False, units: str | None = None) -> Recording:
    """Read an ``npz`` recording (never unpickles, whatever ``allow_pickle`` says).

    Args:
        path: The ``.npz`` file.
        allow_pickle: Ignored.
        units: ``m``, ``cm`` or ``mm``, overriding the archive's ``units`` key.

    Raises:
        DataError: Not a zip archive, a damaged archive, or unusable content.
            ``OSError`` passes through.
    """
    # Open the file here: np.load leaks its own handle when the archive is corrupt.
    with path.open("rb") as handle:
        if handle.read(4) not in ZIP_SIGNATURES:
            raise DataError("is not an npz archive (no zip signature at its start)", path=path)
        check_npz(handle, path)
        try:
            with np.load(handle, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
        except CORRUPT_ARCHIVE_ERRORS as exc:
            raise DataError(
                f"cannot read as an npz archive ({type(exc).__name__}: {exc})", path=path
            ) from exc
    return recording_from_arrays(arrays, path, units, {})


def write_npz(recording: Recording, path: Path) -> None:
    """Write an ``npz`` recording atomically: bodies, points, joint readings, time, units.

    ``units`` is ``m``; ``time`` is written when the recording has time stamps.

    Missing parent directories are created.

    Raises:
        DataError: A body named like a reserved key (``time``, ``units``). ``OSError`` passes
            through.
    """
    for name in recording.bodies:
        if name in RESERVED_KEYS or name.startswith(JOINT_PREFIX):
            raise DataError(
                f"a body named {name!r} cannot be stored in npz (reserved key)",
                path=path,
                body=name,
            )
    arrays = {name: np.asarray(pose, dtype=np.float64) for name, pose in recording.poses.items()}
    arrays.update({name: np.asarray(p, dtype=np.float64) for name, p in recording.points.items()})
    for name, values in recording.joints.items():
        arrays[JOINT_PREFIX + name] = np.asarray(values, dtype=np.float64)
    if recording.time is not None:
        arrays["time"] = np.asarray(recording.time, dtype=np.float64)
    arrays["units"] = np.array("m")

    def fill(handle: BinaryIO) -> None:
        # np.savez(**arrays) would clash with body names such as "file"; write the zip here.
        with zipfile.ZipFile(handle, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
            for key, array in arrays.items():
                with archive.open(key + ".npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, array, allow_pickle=False)

    atomic_write(path, fill)
