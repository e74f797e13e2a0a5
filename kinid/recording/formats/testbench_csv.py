"""Reader for the knee-testbench tracking CSV (format ``testbench``).

The optical-tracking export of the TKA knee testbench (Wilhelm et al., Sensors 2023; the files
``pros_*.csv``) looks like this::

    "base",,,,,,,"tool",,,,,,,"time",
    NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,0,
    0.12375,0.08337,-1.5486,0.46146,0.73339,0.36584,0.33964,-0.16369,...,0.060059,

- The first row names each body over the first of its seven columns and ends with ``time``
  (cells after it, such as the empty one a trailing comma makes, must be empty). Any body names
  are accepted; the real files have ``base`` and ``tool``.
- Per body and row: position ``x, y, z`` in metres, then a unit quaternion **scalar first**
  ``(w, x, y, z)``, the body-to-world rotation; then the time in seconds (about 60 Hz).
- ``NaN`` (or an empty cell) in any of a body's seven cells: the body was not tracked in that
  frame. A body never tracked is left out and listed in ``meta["untracked_bodies"]``.
- The file says nothing about units; they are metres unless ``units=`` says otherwise.

How the quaternion order and the unit were established (from the four ``pros_*`` files):

- Every 4-column block has norm 1 within 1e-5 in every order, and a reordering of the components
  does not change how smooth the signal is (nor the angle between two frames, ``2 acos |q1·q2|``),
  so neither norm nor smoothness can tell the order. The physics can: the tool is fixed to the
  tibia, which rotates about the knee (nearly a hinge) relative to the base. Then some point
  ``r`` fixed in the tool frame stays (nearly) still in the base frame: ``p_rel + R_rel r = c``
  with ``R_rel = R_baseᵀ R_tool`` and ``p_rel = R_baseᵀ (p_tool - p_base)``; a linear least-squares
  fit gives ``r``, ``c`` and a residual. Over all 24 component orders, each read as body-to-world
  or its transpose, a pivot fitted on ``pros_n_2`` (72° of motion) leaves an RMS residual of
  2.9, 3.3, 3.4 and 5.0 mm on ``pros_th_2``, ``pros_th_3``, ``pros_n_2``, ``pros_pld_2`` for
  **scalar first, body-to-world**; every other reading leaves at least 8.5 mm on some file and
  typically 13-25 mm, and scalar last ``(x, y, z, w)`` leaves 60-84 mm (its transpose 30-38 mm).
  The pivot found lies 0.16 m from the tool's origin, a plausible knee-centre distance.
  (Corroborating, not proof: the testbench's own analysis code uses scalar-first quaternion
  libraries, numpy-quaternion and pyquaternion.)
- Units: the base sits still at about 1.55 m from the camera origin (within 0.5 mm over a file)
  and the tool sweeps about 0.2 m while the knee flexes by up to 82°, with a 0.16 m lever:
  metres. In millimetres the whole set-up would be 1.5 mm across.
- The four files have NaN only in their first three rows (tracking start-up); other dropouts are
  read the same way. The tool quaternion changes sign a few times (``q`` and ``-q`` are the same
  rotation), which is harmless.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from kinid.errors import DataError
from kinid.recording.formats.table_csv import (
    first_row,
    read_utf8,
    table_cell,
    table_poses,
    table_time,
)
from kinid.recording.recording import Recording

__all__ = ["TESTBENCH_COLUMNS", "read_testbench", "sniff_testbench"]

TESTBENCH_COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz")
"""The seven columns of each body, in file order (quaternion scalar first)."""

_LAYOUT = (
    "expected a header naming each body over the first of its seven columns (x, y, z, qw, qx, "
    'qy, qz) and then "time", such as "base",,,,,,,"tool",,,,,,,"time"'
)


def _layout(cells: list[str]) -> list[str] | str:
    """The body names of a testbench header row, or why the row is not one."""
    names = [cell.strip() for cell in cells]
    lowered = [name.lower() for name in names]
    if "time" not in lowered:
        return "the header has no 'time' column"
    time_index = lowered.index("time")
    if time_index == 0 or time_index % 7:
        return f"'time' is column {time_index + 1}; it must follow seven columns per body"
    if any(names[time_index + 1 :]):
        return "the header has cells after 'time'"
    bodies = []
    for start in range(0, time_index, 7):
        body = names[start]
        if not body:
            return f"column {start + 1} names no body (each body's first column must)"
        if any(names[start + 1 : start + 7]):
            return f"columns {start + 2}-{start + 7} (of body {body!r}) must be empty"
        if body in bodies:
            return f"body {body!r} appears twice"
        bodies.append(body)
    return bodies


def sniff_testbench(path: Path) -> bool:
    """Whether ``path``'s first row has the testbench layout (``"base",,,,,,,"tool",...``)."""
    return isinstance(_layout(first_row(path)), list)


def read_testbench(
    path: Path, *, allow_pickle: bool = False, units: str | None = None
) -> Recording:
    """Read a knee-testbench tracking CSV (see the module docstring).

    Args:
        path: The ``.csv`` file.
        allow_pickle: Ignored (nothing is unpickled).
        units: ``m``, ``cm`` or ``mm``: the unit of the positions (default ``m``).

    Returns:
        The recording in metres; ``meta`` holds ``format`` (``testbench``), ``quaternion_order``
        (``wxyz``) and ``untracked_bodies`` where some body is never tracked.

    Raises:
        DataError: A header not in the testbench layout, a row with too few cells (a truncated
            file), a cell that is not a finite number, a missing or non-finite time, a
            quaternion that is not of unit norm, no data rows, no body tracked in any frame, or
            time stamps out of order.
    """
    reader = csv.reader(io.StringIO(read_utf8(path), newline=""))
    bodies: list[str] | None = None
    stamps: list[float] = []
    values: list[list[float]] = []
    lines: list[int] = []
    try:
        for cells in reader:
            line = reader.line_num
            if not any(cell.strip() for cell in cells):
                continue
            if bodies is None:
                layout = _layout(cells)
                if isinstance(layout, str):
                    raise DataError(f"line {line}: {layout}; {_LAYOUT}", path=path)
                bodies = layout
                time_index = 7 * len(bodies)
                continue
            if len(cells) <= time_index:
                raise DataError(
                    f"line {line}: the row has {len(cells)} cells; expected {time_index + 1} "
                    f"(7 per body, then time; a truncated or damaged file?)",
                    path=path,
                )
            extra = [i for i in range(time_index + 1, len(cells)) if cells[i].strip()]
            if extra:
                raise DataError(
                    f"line {line}: unexpected value {cells[extra[0]].strip()[:40]!r} in column "
                    f"{extra[0] + 1}, after 'time'",
                    path=path,
                )
            stamp = table_time(cells[time_index], path, line, "time")
            row = []
            for b, body in enumerate(bodies):
                for c, column in enumerate(TESTBENCH_COLUMNS):
                    row.append(table_cell(cells[7 * b + c], path, line, body, f"{body}.{column}"))
            stamps.append(stamp)
            values.append(row)
            lines.append(line)
    except csv.Error as exc:
        raise DataError(f"line {reader.line_num}: malformed CSV ({exc})", path=path) from None
    if bodies is None:
        raise DataError(f"the file is empty; {_LAYOUT}", path=path)
    if not values:
        raise DataError("no data rows after the header", path=path)
    table = np.array(values, dtype=np.float64).reshape(len(values), len(bodies), 7)
    poses, untracked = table_poses(
        table, bodies, path=path, lines=np.array(lines), order="(qw, qx, qy, qz)"
    )
    if not poses:
        raise DataError(f"no body is tracked in any frame (bodies: {', '.join(bodies)})", path=path)
    meta: dict = {"format": "testbench", "quaternion_order": "wxyz"}
    if untracked:
        meta["untracked_bodies"] = untracked
    return Recording.from_arrays(
        poses, np.array(stamps), source=path, units=units or "m", meta=meta
    )
