"""Helpers the CSV recording readers share: text, first row, cells, quaternion poses.

The CSV readers (the kinid wide CSV, Motive, the knee testbench) all read a table of numbers in
which an empty cell means "not tracked", each tracked body has a position and a unit quaternion
per row, and errors name the file, the line, the column and the body.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from kinid.errors import DataError
from kinid.recording.limits import read_bounded

__all__ = [
    "QUATERNION_NORM_TOLERANCE",
    "SNIFF_BYTES",
    "read_utf8",
    "first_row",
    "table_cell",
    "table_time",
    "quaternion_poses",
    "table_poses",
]

QUATERNION_NORM_TOLERANCE = 1e-2
"""Largest ``|norm - 1|`` of a file's quaternion that is normalised rather than rejected."""

SNIFF_BYTES = 4096
"""How much of a file :func:`first_row` reads."""


def read_utf8(path: Path) -> str:
    """The whole file as text (UTF-8, a byte-order mark removed).

    Raises:
        DataError: The file is not UTF-8 (naming the first bad byte), or larger than the limit
            on recordings (:mod:`kinid.recording.limits`). ``OSError`` passes through.
    """
    try:
        return read_bounded(path).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"is not UTF-8 text (byte {exc.start})", path=path) from None


def first_row(path: Path) -> list[str]:
    """The cells of the file's first CSV row, from its first few KiB, for a format's ``sniff``.

    Returns:
        The cells (not stripped); ``[]`` for a file that is empty, unreadable or not CSV.
    """
    try:
        with path.open("rb") as handle:
            head = handle.read(SNIFF_BYTES)
    except OSError:
        return []
    text = head.decode("utf-8-sig", errors="replace")
    if not text:
        return []
    try:
        return next(csv.reader([text.splitlines()[0]]), [])
    except csv.Error:
        return []


def table_cell(text: str, path: Path, line: int, body: str | None, column: str) -> float:
    """One number of a CSV table: empty (or ``nan``) is NaN; text or infinity is refused.

    Raises:
        DataError: Naming the file, line, column and body.
    """
    text = text.strip()
    if not text:
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise DataError(
            f"line {line}: column {column!r}: cannot read {text[:40]!r} as a number",
            path=path,
            body=body,
        ) from None
    if math.isinf(value):  # inf, 1e999
        raise DataError(
            f"line {line}: column {column!r}: {text[:40]!r} is not a finite number",
            path=path,
            body=body,
        )
    return value


def table_time(text: str, path: Path, line: int, column: str) -> float:
    """A row's time stamp: a :func:`table_cell` that must be there and finite.

    Raises:
        DataError: Text, empty, ``nan`` or infinite, naming the file and line.
    """
    stamp = table_cell(text, path, line, None, column)
    if not math.isfinite(stamp):
        raise DataError(f"line {line}: time {text.strip()!r} is not a finite number", path=path)
    return stamp


def quaternion_poses(
    positions: np.ndarray,
    quaternions: np.ndarray,
    *,
    path: Path,
    body: str,
    lines: np.ndarray,
    order: str,
) -> np.ndarray:
    """Homogeneous poses from per-frame positions and scalar-first quaternions.

    Args:
        positions: ``(m, 3)`` positions in the file's unit; NaN where not tracked.
        quaternions: ``(m, 4)`` quaternions ``(w, x, y, z)``; NaN where not tracked.
        path: The file, for error messages.
        body: The body, for error messages.
        lines: ``(m,)`` the file line of each frame, for error messages.
        order: How the file writes the quaternion (``"(qx, qy, qz, qw)"``), for error messages.

    Returns:
        ``(m, 4, 4)`` float64 poses, a NaN matrix in every frame with any NaN among the seven
        values; quaternions are normalised.

    Raises:
        DataError: A tracked quaternion's norm is off 1 by more than
            :data:`QUATERNION_NORM_TOLERANCE`.
    """
    frames = positions.shape[0]
    tracked = ~(np.isnan(positions).any(axis=1) | np.isnan(quaternions).any(axis=1))
    with np.errstate(over="ignore", invalid="ignore"):  # huge cells give an inf norm
        norms = np.linalg.norm(quaternions, axis=1)
    bad = tracked & ~(np.abs(norms - 1.0) <= QUATERNION_NORM_TOLERANCE)
    if bad.any():
        frame = int(np.argmax(bad))
        raise DataError(
            f"line {int(lines[frame])}: the quaternion {order} has norm {norms[frame]:.6g}; "
            f"expected a unit quaternion (within {QUATERNION_NORM_TOLERANCE})",
            path=path,
            body=body,
        )
    poses = np.full((frames, 4, 4), np.nan)
    w, x, y, z = (quaternions[tracked] / norms[tracked, None]).T
    poses[tracked, :3, :3] = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )
    poses[tracked, :3, 3] = positions[tracked]
    poses[tracked, 3] = (0.0, 0.0, 0.0, 1.0)
    return poses


def table_poses(
    table: np.ndarray, bodies: list[str], *, path: Path, lines: np.ndarray, order: str
) -> tuple[dict[str, np.ndarray], list[str]]:
    """Poses of every body from an ``(m, n_bodies, 7)`` table of position and ``(w, x, y, z)``.

    Returns:
        ``(poses, untracked)``: body → ``(m, 4, 4)`` poses for the bodies tracked in some frame,
        and the names of those never tracked (a recording cannot hold them).

    Raises:
        DataError: As :func:`quaternion_poses`.
    """
    poses: dict[str, np.ndarray] = {}
    untracked: list[str] = []
    for b, name in enumerate(bodies):
        pose = quaternion_poses(
            table[:, b, :3], table[:, b, 3:], path=path, body=name, lines=lines, order=order
        )
        if np.isnan(pose[:, 0, 0]).all():
            untracked.append(name)
        else:
            poses[name] = pose
    return poses, untracked
