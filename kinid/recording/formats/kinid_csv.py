"""The ``csv`` recording format: the kinid wide CSV (one row per frame, seven columns per body).

UTF-8 text, comma-separated (or, when the header has no comma, semicolon- or tab-separated, as
spreadsheets export it; with semicolons a decimal comma is read as a point), one row per
frame::

    # any comment
    # units: mm
    time,hand.x,hand.y,hand.z,hand.qw,hand.qx,hand.qy,hand.qz,thumb tip.x,...
    0.0,12.5,0.0,3.0,1.0,0.0,0.0,0.0,,,,,,,
    0.01,12.6,0.1,3.0,0.9998,0.02,0.0,0.0,40.1,2.0,3.0,1.0,0.0,0.0,0.0

- Leading lines whose first non-blank character is ``#`` are comments, as are blank lines
  before the header. A comment ``# units: <unit>`` (``m``, ``cm`` or ``mm``, case-insensitive)
  gives the length unit of the positions; without one they are in metres. Other comments are
  ignored. Comments are only recognised before the header row.
- The first other row is the header. Surrounding whitespace in header cells is ignored, and
  the header is matched case-insensitively except for body names.
- ``time`` is optional; if present it must be the first column, in seconds, and every data row
  must have a number there.
- Every tracked body has exactly seven columns ``<body>.x``, ``<body>.y``, ``<body>.z`` (the
  position of the body frame in the world frame) and ``<body>.qw``, ``<body>.qx``,
  ``<body>.qy``, ``<body>.qz`` (its orientation, a unit quaternion, scalar first). A column
  name is split at its *last* dot, so body names may contain spaces and dots
  (``thumb.tip.qw`` is component ``qw`` of body ``thumb.tip``). The seven columns may come in
  any order; bodies keep the order in which they first appear.
- Each later non-empty row is one frame, with as many cells as the header. An empty cell or
  ``NaN`` means "not tracked": if any of a body's seven cells in a row is empty or NaN, the
  body is missing in that frame.
- A body with only the three columns ``<body>.x``, ``<body>.y``, ``<body>.z`` is measured by
  position only (a laser tracker's reflector, one marker).
- A column ``joint:<coordinate>`` holds the robot's reading of that joint coordinate (the
  model's coordinate names; radians or metres, not scaled by the units comment); an empty cell
  or ``NaN`` means no reading in that frame.
- A quaternion whose norm is off 1 by more than 0.01 is an error (it is usually a column
  mix-up); smaller deviations (rounding) are normalised away.
- Errors name the line (1-based, counting comment lines) and the column or body at fault:
  a body lacking some of its seven columns, a column that is neither ``time`` nor
  ``<body>.<x|y|z|qw|qx|qy|qz>``, a repeated column, a cell that is not a finite number
  (``inf``, ``1e999``), a row with a different cell count, no data rows.
- Time stamps must increase; see :meth:`kinid.recording.recording.Recording.from_arrays` for
  repeated rows (an exact repeat is dropped) and rows out of order (an error naming the frame).

:func:`write_kinid_csv` writes ``# units: m``, the ``time`` column when the recording has
time stamps, and the shortest decimal that reads back exactly (``repr``) for every number,
with ``qw >= 0`` and empty cells where a body is missing.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from kinid.atomic import atomic_write_text
from kinid.errors import DataError
from kinid.formatting import fmt_float
from kinid.geometry import np_matrix_to_quat, np_quat_to_matrix
from kinid.recording.formats.table_csv import (
    QUATERNION_NORM_TOLERANCE,
    read_utf8,
    table_cell,
    table_time,
)
from kinid.recording.recording import Recording
from kinid.recording.units import UNIT_SCALES

__all__ = ["CSV_COMPONENTS", "read_kinid_csv", "write_kinid_csv"]

CSV_COMPONENTS = ("x", "y", "z", "qw", "qx", "qy", "qz")
"""The seven per-body column suffixes of the wide CSV format, in the order they are written."""
POINT_COMPONENTS = CSV_COMPONENTS[:3]
"""The columns of a body measured by position only."""
JOINT_COLUMN = "joint:"
"""Prefix of a joint reading's column (``joint:elbow``)."""


def _csv_error(path: Path, line: int, reason: str, body: str | None = None) -> DataError:
    return DataError(f"line {line}: {reason}", path=path, body=body)


def _delimiter(header: str) -> str:
    """``,``; or ``;`` / a tab when the header line has no comma but those (spreadsheets)."""
    if "," in header:
        return ","
    for candidate in (";", "\t"):
        if candidate in header:
            return candidate
    return ","


def _short(name: str, limit: int = 60) -> str:
    """A column or body name cut for a one-line message."""
    return name if len(name) <= limit else name[: limit - 3] + "..."


def _parse_header(
    cells: list[str], path: Path, line: int
) -> tuple[bool, dict[str, dict[str, int]], dict[str, int]]:
    """Whether there is a time column, body → component → column index, joint → column index."""
    names = [cell.strip() for cell in cells]
    has_time = bool(names) and names[0].lower() == "time"
    bodies: dict[str, dict[str, int]] = {}
    joints: dict[str, int] = {}
    seen: set[tuple[str, str]] = set()
    expected = "'time' (first), '<body>.<" + "|".join(CSV_COMPONENTS) + ">' or 'joint:<coordinate>'"
    for index, name in enumerate(names):
        if index == 0 and has_time:
            continue
        if name.lower() == "time":
            raise _csv_error(path, line, f"column {index + 1} 'time' must be the first column")
        if name.lower().startswith(JOINT_COLUMN):
            joint = name[len(JOINT_COLUMN) :].strip()
            if not joint:
                raise _csv_error(path, line, f"column {index + 1} {name!r} names no joint")
            if joint in joints:
                raise _csv_error(path, line, f"column {name!r} appears twice")
            joints[joint] = index
            continue
        body, dot, component = name.rpartition(".")
        component = component.lower()
        if not dot or component not in CSV_COMPONENTS:
            raise _csv_error(
                path,
                line,
                f"unknown column {index + 1} {_short(name)!r}; expected {expected} (the kinid "
                "wide CSV format)",
            )
        if not body:
            raise _csv_error(path, line, f"column {index + 1} {name!r} has no body name")
        if (body, component) in seen:
            raise _csv_error(path, line, f"column {name!r} appears twice", body=body)
        seen.add((body, component))
        bodies.setdefault(body, {})[component] = index
    for body, columns in bodies.items():
        lacking = [c for c in CSV_COMPONENTS if c not in columns]
        if lacking and set(columns) != set(POINT_COMPONENTS):
            raise _csv_error(
                path,
                line,
                f"the body lacks column(s) {', '.join('.' + c for c in lacking)}; each body needs "
                f"the columns <body>.{'/'.join(CSV_COMPONENTS)}, or only .x/.y/.z when it is "
                "measured by position (separated by commas, or by semicolons or tabs "
                "throughout)",
                body=_short(body),
            )
    if not bodies:
        raise _csv_error(path, line, f"the header names no body columns; expected {expected}")
    return has_time, bodies, joints


def read_kinid_csv(
    path: Path, *, allow_pickle: bool = False, units: str | None = None
) -> Recording:
    """Read a kinid wide CSV recording (see the module docstring).

    Args:
        path: The ``.csv`` file.
        allow_pickle: Ignored (nothing is unpickled).
        units: ``m``, ``cm`` or ``mm``, overriding the file's ``# units:`` comment.

    Raises:
        DataError: Naming the line and the column or body at fault (see the module docstring).
            ``OSError`` passes through.
    """
    text = read_utf8(path)
    lines = io.StringIO(text, newline="").readlines()  # split as the csv module does
    file_units = "m"
    start = 0
    while start < len(lines):
        stripped = lines[start].strip()
        if stripped and not stripped.startswith("#"):
            break
        key, colon, value = stripped.lstrip("#").partition(":")
        if colon and key.strip().lower() == "units":
            file_units = value.strip().lower()
            if units is None and file_units not in UNIT_SCALES:
                raise _csv_error(
                    path,
                    start + 1,
                    f"unknown unit {value.strip()!r} in the units comment; valid: "
                    + ", ".join(UNIT_SCALES),
                )
        start += 1
    delimiter = _delimiter(lines[start] if start < len(lines) else "")
    decimal_comma = delimiter == ";"  # European spreadsheet exports: "1,5;2,25"
    rows = csv.reader(io.StringIO("".join(lines[start:]), newline=""), delimiter=delimiter)
    header: list[str] | None = None
    has_time, bodies, joints = False, {}, {}
    stamps: list[float] = []
    values: list[list[float]] = []  # per row: the cells of the body columns, in header order
    row_lines: list[int] = []  # per row: its line in the file
    try:
        for cells in rows:
            line = start + rows.line_num
            if not cells or (len(cells) == 1 and not cells[0].strip()):
                continue  # a blank line
            if header is None:
                header = cells
                has_time, bodies, joints = _parse_header(cells, path, line)
                continue
            if decimal_comma:
                cells = [cell.replace(",", ".") for cell in cells]
            if len(cells) != len(header):
                raise _csv_error(
                    path, line, f"the row has {len(cells)} cells; the header has {len(header)}"
                )
            if has_time:
                stamps.append(table_time(cells[0], path, line, "time"))
            row = []
            for body, columns in bodies.items():
                for component in CSV_COMPONENTS:
                    index = columns.get(component)
                    if index is None:  # a point-tracked body
                        row.append(np.nan)
                        continue
                    row.append(table_cell(cells[index], path, line, None, f"{body}.{component}"))
            for joint, index in joints.items():
                row.append(table_cell(cells[index], path, line, None, JOINT_COLUMN + joint))
            values.append(row)
            row_lines.append(line)
    except csv.Error as exc:
        raise _csv_error(path, start + rows.line_num, f"malformed CSV ({exc})") from None
    if header is None:
        raise DataError("no header row (the file is empty or only comments)", path=path)
    if not values:
        raise DataError("no data rows after the header", path=path)
    everything = np.array(values, dtype=np.float64)
    table = everything[:, : 7 * len(bodies)].reshape(len(values), len(bodies), 7)
    readings = {joint: everything[:, 7 * len(bodies) + k] for k, joint in enumerate(joints)}
    poses: dict[str, np.ndarray] = {}
    points: dict[str, np.ndarray] = {}
    for b, (body, columns) in enumerate(bodies.items()):
        block = table[:, b]  # (m, 7): x y z qw qx qy qz
        if "qw" not in columns:
            points[body] = block[:, :3].copy()
            continue
        tracked = ~np.isnan(block).any(axis=1)
        pose = np.full((len(values), 4, 4), np.nan)
        with np.errstate(over="ignore", invalid="ignore"):  # huge cells give an inf norm
            norms = np.linalg.norm(block[:, 3:], axis=1)
        bad = tracked & (np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE)
        if bad.any():
            frame = int(np.argmax(bad))
            raise _csv_error(
                path,
                row_lines[frame],
                f"the quaternion (qw, qx, qy, qz) = {block[frame, 3:].tolist()} has norm "
                f"{norms[frame]:.6g}; expected a unit quaternion (within "
                f"{QUATERNION_NORM_TOLERANCE}), scalar first",
                body=body,
            )
        for frame in np.flatnonzero(tracked):
            pose[frame] = np.eye(4)
            pose[frame, :3, :3] = np_quat_to_matrix(block[frame, 3:])
            pose[frame, :3, 3] = block[frame, :3]
        poses[body] = pose
    return Recording.from_arrays(
        poses,
        np.array(stamps) if has_time else None,
        source=path,
        units=units or file_units,
        meta={},
        points=points,
        joints=readings,
    )


def write_kinid_csv(recording: Recording, path: Path) -> None:
    """Write a recording atomically as kinid wide CSV, in metres (see the module docstring).

    Raises:
        DataError: A body name that is empty or has surrounding whitespace. ``OSError`` passes
            through.
    """
    for name in recording.bodies:
        if not name or name != name.strip():
            raise DataError(
                "a CSV body name must be non-empty without surrounding whitespace",
                path=path,
                body=name,
            )
    header = ["time"] if recording.time is not None else []
    for name in recording.poses:
        header += [f"{name}.{c}" for c in CSV_COMPONENTS]
    for name in recording.points:
        header += [f"{name}.{c}" for c in POINT_COMPONENTS]
    header += [JOINT_COLUMN + name for name in recording.joints]
    buffer = io.StringIO()
    buffer.write("# kinid recording, wide CSV format (kinid.recording.formats.kinid_csv)\n")
    buffer.write("# units: m\n")
    quoting = csv.QUOTE_ALL if header[0].startswith("#") else csv.QUOTE_MINIMAL
    csv.writer(buffer, lineterminator="\n", quoting=quoting).writerow(header)
    writer = csv.writer(buffer, lineterminator="\n")
    tracked = recording.tracked()
    for frame in range(recording.n_frames):
        row = [] if recording.time is None else [fmt_float(recording.time[frame])]
        for name, pose in recording.poses.items():
            if not tracked[name][frame]:
                row += [""] * 7
                continue
            quat = np_matrix_to_quat(pose[frame, :3, :3])
            row += [fmt_float(v) for v in pose[frame, :3, 3]] + [fmt_float(v) for v in quat]
        for name, point in recording.points.items():
            row += [""] * 3 if not tracked[name][frame] else [fmt_float(v) for v in point[frame]]
        for values in recording.joints.values():
            row.append("" if np.isnan(values[frame]) else fmt_float(values[frame]))
        writer.writerow(row)
    atomic_write_text(path, buffer.getvalue())
