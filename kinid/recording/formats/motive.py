"""Reader for OptiTrack Motive CSV exports (format ``motive``).

A Motive CSV export (format version 1.2x, e.g. 1.23) looks like this::

    Format Version,1.23,Take Name,Take 1,...,Export Frame Rate,120.000000,...,
        Rotation Type,Quaternion,Length Units,Millimeters,Coordinate Space,Global
    (blank line)
    ,Type,Rigid Body,Rigid Body,...,Rigid Body Marker,...,Marker,...
    ,Name,ZF DP,ZF DP,...,ZF DP:Marker1,...,Unlabeled 1283,...
    ,ID,F5D2...,F5D2...,...
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Position,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,X,...
    0,0.000000,-0.544008,-0.621863,0.225671,-0.516153,-1117.415894,704.125916,-389.244720,...

- Row 1 holds ``key,value`` pairs. ``Rotation Type`` must be ``Quaternion`` (an Euler export is
  refused, naming the type found); ``Length Units`` (``Millimeters``, ``Centimeters``, ``Meters``)
  gives the unit of the positions unless ``units=`` overrides it, and a file without it needs
  ``units=``. ``Format Version``, ``Take Name``, ``Export Frame Rate`` (else ``Capture Frame
  Rate``), ``Capture Start Time`` etc. are kept in :attr:`Recording.meta`.
- The header rows are told apart by their second cell (``Type``, ``Name``, ``ID``, others such as
  ``Parent`` are ignored; the one with an empty second cell says ``Rotation``/``Position`` per
  column), up to the row that starts with ``Frame``; its second column is the time in seconds.
- Only columns of type ``Rigid Body`` are read: per rigid body name (kept as written, spaces
  included) the ``Rotation`` X, Y, Z, W (a unit quaternion, scalar *last*; converted to kinid's
  scalar-first order) and the ``Position`` X, Y, Z of the body frame in the world frame. Other
  rigid-body columns (``Mean Marker Error``, ``Marker Quality``) and every marker column are
  ignored. The quaternion is Motive's body-to-world rotation: with this reading the file's own
  ``Rigid Body Marker`` columns are reproduced exactly (``p + R m`` with constant ``m``).
- An empty cell is a body lost in that frame: if any of its seven cells is empty the body is
  missing (NaN) in that frame. A rigid body never tracked in the take is left out of the
  recording and listed in ``meta["untracked_bodies"]`` (a recording body must be tracked at
  least once).
- Errors name the line: a row with a different cell count (a truncated file), fewer or more data
  rows than ``Total Exported Frames``, a cell that is not a finite number (``inf`` is refused, an
  empty cell means "not tracked"), a quaternion whose norm is off 1 by more than
  :data:`kinid.recording.formats.table_csv.QUATERNION_NORM_TOLERANCE`, a rigid body lacking one
  of its seven columns. Time stamps must increase (see
  :meth:`kinid.recording.recording.Recording.from_arrays`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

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
from kinid.recording.units import resolve_unit

__all__ = ["MOTIVE_LENGTH_UNITS", "read_motive", "sniff_motive"]

MOTIVE_LENGTH_UNITS = ("Millimeters", "Centimeters", "Meters")
"""How Motive writes ``Length Units`` (any spelling in
:data:`kinid.recording.units.UNIT_ALIASES` is read)."""

_SIGNATURE = "Format Version"
_COMPONENTS = (  # (kind, axis) of a rigid body's seven columns, in the order they are stored
    ("position", "X"),
    ("position", "Y"),
    ("position", "Z"),
    ("rotation", "W"),
    ("rotation", "X"),
    ("rotation", "Y"),
    ("rotation", "Z"),
)


def sniff_motive(path: Path) -> bool:
    """Whether ``path`` starts like a Motive CSV export (first cell ``Format Version``)."""
    cells = first_row(path)
    return bool(cells) and cells[0].strip() == _SIGNATURE


def _number(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _metadata(cells: list[str]) -> dict[str, str]:
    """The ``key,value,...`` pairs of the first row (keys stripped, empty keys dropped)."""
    cells = [cell.strip() for cell in cells]
    return {key: value for key, value in zip(cells[0::2], cells[1::2], strict=False) if key}


def _units(info: dict[str, str], units: str | None, path: Path) -> str:
    found = info.get("Length Units")
    return resolve_unit(units, found, "'Length Units'", path, shown=MOTIVE_LENGTH_UNITS)


def _meta(info: dict[str, str]) -> dict:
    """The take's facts kept in :attr:`Recording.meta` (JSON-serialisable)."""
    meta: dict = {"format": "motive"}
    texts = {
        "format_version": "Format Version",
        "take_name": "Take Name",
        "capture_start_time": "Capture Start Time",
        "rotation_type": "Rotation Type",
        "length_units": "Length Units",
        "coordinate_space": "Coordinate Space",
    }
    for key, name in texts.items():
        if info.get(name):
            meta[key] = info[name]
    export_rate = _number(info.get("Export Frame Rate"))
    capture_rate = _number(info.get("Capture Frame Rate"))
    rate = export_rate if export_rate is not None else capture_rate
    if rate is not None:
        meta["frame_rate"] = rate
    if capture_rate is not None:
        meta["capture_frame_rate"] = capture_rate
    return meta


class _CsvReader(Protocol):
    """What :func:`csv.reader` returns."""

    line_num: int

    def __iter__(self) -> Iterator[list[str]]: ...


def _numbered(reader: _CsvReader) -> Iterator[tuple[int, list[str]]]:
    """``(line, cells)`` for each row of a ``csv.reader`` (the line where the row ends)."""
    for cells in reader:
        yield reader.line_num, cells


def _header(
    rows: Iterator[tuple[int, list[str]]], path: Path
) -> tuple[dict[str, list[str]], list[str], int]:
    """Read the header rows up to the ``Frame`` row.

    Returns:
        Label (``Type``, ``Name``, ``ID``, ``""`` for the Rotation/Position row, ...) → row, the
        ``Frame`` row, and its line.
    """
    labelled: dict[str, list[str]] = {}
    for line, cells in rows:
        if not any(cell.strip() for cell in cells):
            continue
        if cells[0].strip() == "Frame":
            return labelled, cells, line
        if cells[0].strip():
            raise DataError(
                f"line {line}: expected a header row (',Type,...', ',Name,...', ',ID,...', "
                f"',,Rotation,...') or the 'Frame,Time (Seconds),...' row; got a row starting "
                f"{cells[0].strip()[:40]!r}",
                path=path,
            )
        label = cells[1].strip() if len(cells) > 1 else ""
        labelled[label] = cells
    raise DataError(
        "no 'Frame,Time (Seconds),...' header row (the file is truncated or not a Motive export)",
        path=path,
    )


def _rigid_body_columns(
    labelled: dict[str, list[str]], frame_row: list[str], path: Path, line: int
) -> dict[str, list[int]]:
    """Rigid body name → its seven column indices in :data:`_COMPONENTS` order."""
    for label, what in (("Type", "',Type,...'"), ("Name", "',Name,...'"), ("", "',,Rotation,...'")):
        if label not in labelled:
            raise DataError(f"the header lacks the {what} row", path=path)
    width = len(frame_row)
    for label, cells in labelled.items():
        if len(cells) != width:
            raise DataError(
                f"the header row {label or '(Rotation/Position)'!r} has {len(cells)} cells; the "
                f"'Frame' row (line {line}) has {width}",
                path=path,
            )
    types, names, kinds = labelled["Type"], labelled["Name"], labelled[""]
    found: dict[str, dict[tuple[str, str], int]] = {}
    for index in range(2, width):
        if types[index].strip() != "Rigid Body":
            continue
        name = names[index].strip()
        key = (kinds[index].strip().lower(), frame_row[index].strip().upper())
        if key not in _COMPONENTS:
            continue  # Mean Marker Error, Marker Quality, ...
        columns = found.setdefault(name, {})
        if key in columns:
            raise DataError(
                f"rigid body column {key[0].capitalize()} {key[1]} appears twice (columns "
                f"{columns[key] + 1} and {index + 1})",
                path=path,
                body=name,
            )
        columns[key] = index
    if not found:
        kinds_found = sorted({t.strip() for t in types[2:] if t.strip()})
        raise DataError(
            "the export has no rigid body columns (column types found: "
            f"{', '.join(kinds_found) or 'none'}); export the rigid bodies from Motive",
            path=path,
        )
    bodies: dict[str, list[int]] = {}
    for name, columns in found.items():
        lacking = [f"{k.capitalize()} {a}" for k, a in _COMPONENTS if (k, a) not in columns]
        if lacking:
            raise DataError(
                f"the rigid body lacks column(s) {', '.join(lacking)}; each needs Rotation X, Y, "
                "Z, W and Position X, Y, Z",
                path=path,
                body=name,
            )
        bodies[name] = [columns[key] for key in _COMPONENTS]
    return bodies


def read_motive(path: Path, *, allow_pickle: bool = False, units: str | None = None) -> Recording:
    """Read a Motive CSV export's rigid bodies (see the module docstring).

    Args:
        path: The ``.csv`` export.
        allow_pickle: Ignored (nothing is unpickled).
        units: ``m``, ``cm`` or ``mm``, overriding the header's ``Length Units``.

    Returns:
        The recording in metres; ``meta`` holds ``format`` (``motive``), ``frame_rate`` (the
        export frame rate), ``format_version``, ``take_name``, ``capture_start_time`` and
        ``untracked_bodies`` where present.

    Raises:
        DataError: Not a Motive export, a rotation type other than Quaternion, an unknown or
            missing length unit, a damaged or truncated file, or no usable rigid body.
    """
    reader = csv.reader(io.StringIO(read_utf8(path), newline=""))
    rows = _numbered(reader)
    try:
        first = next(rows, (0, []))[1]
        if not first or first[0].strip() != _SIGNATURE:
            got = first[0].strip()[:40] if first else ""
            raise DataError(
                f"is not a Motive CSV export: its first cell is {got!r}, expected {_SIGNATURE!r}",
                path=path,
            )
        info = _metadata(first)
        rotation = info.get("Rotation Type", "Quaternion")
        if rotation.lower() != "quaternion":
            raise DataError(
                f"Rotation Type is {rotation!r}; only Quaternion exports can be read (export "
                "again from Motive with Rotation Type = Quaternion)",
                path=path,
            )
        file_units = _units(info, units, path)
        labelled, frame_row, frame_line = _header(rows, path)
        if len(frame_row) < 2 or not frame_row[1].strip().lower().startswith("time"):
            raise DataError(
                f"line {frame_line}: the second column must be 'Time (Seconds)'", path=path
            )
        bodies = _rigid_body_columns(labelled, frame_row, path, frame_line)
        width = len(frame_row)
        stamps: list[float] = []
        values: list[list[float]] = []
        lines: list[int] = []
        for line, cells in rows:
            if not any(cell.strip() for cell in cells):
                continue
            if len(cells) != width:
                raise DataError(
                    f"line {line}: the row has {len(cells)} cells; the header has {width} (a "
                    "truncated or damaged file?)",
                    path=path,
                )
            stamp = table_time(cells[1], path, line, "Time (Seconds)")
            row = []
            for name, columns in bodies.items():
                for (kind, axis), index in zip(_COMPONENTS, columns, strict=True):
                    column = f"{kind.capitalize()} {axis}"
                    row.append(table_cell(cells[index], path, line, name, column))
            stamps.append(stamp)
            values.append(row)
            lines.append(line)
    except csv.Error as exc:
        raise DataError(f"line {reader.line_num}: malformed CSV ({exc})", path=path) from None
    if not values:
        raise DataError("no data rows after the 'Frame' header row", path=path)
    expected = _number(info.get("Total Exported Frames"))
    if expected is not None and int(expected) != len(values):
        raise DataError(
            f"the header says {int(expected)} exported frames but the file has {len(values)} "
            "data rows (a truncated or edited file?)",
            path=path,
        )
    table = np.array(values, dtype=np.float64).reshape(len(values), len(bodies), 7)
    poses, untracked = table_poses(
        table, bodies, path=path, lines=np.array(lines), order="Rotation (X, Y, Z, W)"
    )
    if not poses:
        raise DataError(
            f"no rigid body is tracked in any frame (rigid bodies: {', '.join(bodies)})",
            path=path,
        )
    meta = _meta(info)
    if untracked:
        meta["untracked_bodies"] = untracked
    return Recording.from_arrays(poses, np.array(stamps), source=path, units=file_units, meta=meta)
