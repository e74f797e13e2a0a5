"""Reading and writing recording files (tracked body poses over time).

:func:`read_recording` picks a reader from :data:`RECORDING_FORMATS` by the ``format`` argument or
else by the file's extension, and returns a :class:`kinid.recording.recording.Recording` in metres.
:func:`write_recording` writes ``npz`` or ``csv`` atomically. Every problem with a file (missing,
a directory, unreadable, corrupt, unusable content) raises :class:`kinid.DataError` naming it.
More formats are added with :func:`register_recording_format`.

Formats
-------
``npz`` (``.npz``)
    A NumPy archive (``np.savez``) with one ``(frames, 4, 4)`` array per body, keyed by the body
    name: homogeneous world poses, NaN in a frame where the body was not tracked. Two keys are
    reserved: ``time``, an optional ``(frames,)`` array of time stamps in seconds, and ``units``,
    an optional 0-d string array with the length unit of the positions (``np.array("mm")``;
    ``m``, ``cm`` or ``mm``, default ``m``). It is always loaded with ``allow_pickle=False``.

``npy`` (``.npy``)
    A pickled dict of such arrays, as written by ``np.save(path, {"body": poses, ...})`` (the
    reference implementation's format); ``time`` and ``units`` keys are read as for ``npz``.
    Unpickling can in general run arbitrary code, so it is read only with ``allow_pickle=True``
    (the CLI's ``--allow-pickle``); pass it only for files you trust. kinid unpickles it with
    :func:`kinid.recording.formats.npy_pickle.read_npy_dict`, which knows only NumPy's array helpers and rebuilds
    each array after checking its shape, type and size, so a damaged or hostile file is refused
    (DataError) instead of running code or crashing the interpreter.

``csv`` (``.csv``) — the kinid wide CSV format
    UTF-8 text, comma-separated, one row per frame::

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
    - A quaternion whose norm is off 1 by more than 0.01 is an error (it is usually a column
      mix-up); smaller deviations (rounding) are normalised away.
    - Errors name the line (1-based, counting comment lines) and the column or body at fault:
      a body lacking some of its seven columns, a column that is neither ``time`` nor
      ``<body>.<x|y|z|qw|qx|qy|qz>``, a repeated column, a cell that is not a finite number
      (``inf``, ``1e999``), a row with a different cell count, no data rows.
    - Time stamps must increase; see :meth:`kinid.recording.recording.Recording.from_arrays` for repeated
      rows (an exact repeat is dropped) and rows out of order (an error naming the frame).

    :func:`write_recording` writes ``# units: m``, the ``time`` column when the recording has
    time stamps, and the shortest decimal that reads back exactly (``repr``) for every number,
    with ``qw >= 0`` and empty cells where a body is missing.

Readers registered by other modules (read-only): ``motive`` (OptiTrack Motive CSV exports,
:mod:`kinid.recording.formats.motive`), ``testbench`` (the knee testbench CSVs, :mod:`kinid.recording.formats.testbench_csv`)
and ``c3d`` (marker clusters fitted as rigid bodies, :mod:`kinid.recording.formats.c3d`). The CSV readers share
the ``.csv`` suffix and are told apart by their header.
"""

from __future__ import annotations

import csv
import io
import math
import os
import struct
import sys
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from kinid.atomic import atomic_write_text
from kinid.errors import DataError, DuplicateNameError
from kinid.formatting import fmt_float
from kinid.geometry import np_matrix_to_quat, np_quat_to_matrix
from kinid.recording.formats.npy_pickle import read_npy_dict
from kinid.recording.recording import UNIT_SCALES, Recording

__all__ = [
    "RecordingFormat",
    "RecordingReader",
    "RecordingWriter",
    "RECORDING_FORMATS",
    "CSV_COMPONENTS",
    "QUATERNION_NORM_TOLERANCE",
    "read_recording",
    "write_recording",
    "register_recording_format",
]

CSV_COMPONENTS = ("x", "y", "z", "qw", "qx", "qy", "qz")
"""The seven per-body column suffixes of the wide CSV format, in the order they are written."""

QUATERNION_NORM_TOLERANCE = 1e-2
"""Largest ``|norm - 1|`` of a CSV quaternion that is normalised rather than rejected."""

_RESERVED_KEYS = ("time", "units")

# What np.load / zipfile / zlib raise on a damaged .npz or .npy (a header claiming a huge array
# gives MemoryError; a bad header TypeError/ValueError/SyntaxError; a bad archive the rest).
_CORRUPT_ERRORS = (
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


class RecordingReader(Protocol):
    """Reads one file into a recording in metres, raising DataError for bad content."""

    def __call__(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read ``path``; ``units``, when given, overrides the file's own length unit."""
        ...


RecordingWriter = Callable[[Recording, Path], None]
"""Writes a recording to a path atomically: ``writer(recording, path)``."""


@dataclass(frozen=True)
class RecordingFormat:
    """A registered recording file format.

    Attributes:
        name: The name passed as ``format=`` (lower case).
        suffixes: File name endings that select it, lower case with the dot (``(".csv",)``).
        reader: Reads a file: ``reader(path, *, allow_pickle, units) -> Recording``. It may let
            ``OSError`` through; :func:`read_recording` turns that into DataError.
        description: One line for listings and error messages.
        writer: Writes a file, or None when the format is read-only.
        sniff: For a suffix several formats share (``.csv``), a cheap check that a file is in
            this format; formats with a sniff that says yes win over those without one.
    """

    name: str
    suffixes: tuple[str, ...]
    reader: RecordingReader
    description: str
    writer: RecordingWriter | None = None
    sniff: Callable[[Path], bool] | None = None


RECORDING_FORMATS: dict[str, RecordingFormat] = {}
"""Format name → format, in registration order (which is also the order of suffix matching)."""


def register_recording_format(fmt: RecordingFormat, *, replace: bool = False) -> RecordingFormat:
    """Add a format to :data:`RECORDING_FORMATS`.

    Raises:
        DuplicateNameError: A format of that name exists and ``replace`` is False.
    """
    if fmt.name in RECORDING_FORMATS and not replace:
        raise DuplicateNameError("recording format", fmt.name)
    RECORDING_FORMATS[fmt.name] = fmt
    return fmt


def _listing(formats: Mapping[str, RecordingFormat]) -> str:
    return ", ".join(f"{f.name} ({', '.join(f.suffixes)})" for f in formats.values()) or "(none)"


def _resolve(
    path: Path, format: str | None, formats: Mapping[str, RecordingFormat], what: str
) -> RecordingFormat:
    """The format named by ``format``, or else the one ``path``'s name ends with.

    Where several formats share the matching suffix, the first whose ``sniff`` accepts the file
    wins, else the first registered without a ``sniff``.
    """
    if format is not None:
        fmt = formats.get(format.lower())
        if fmt is None:
            raise DataError(
                f"unknown {what} format {format!r}; valid formats: {_listing(formats)}",
                path=path,
            )
        return fmt
    name = path.name.lower()
    matches = [f for f in formats.values() if any(name.endswith(s) for s in f.suffixes)]
    if not matches:
        raise DataError(
            f"cannot tell the {what} format from the file name; valid formats (and their "
            f"extensions): {_listing(formats)}; or pass the format explicitly",
            path=path,
        )
    longest = max(max(len(s) for s in f.suffixes if name.endswith(s)) for f in matches)
    matches = [
        f for f in matches if any(name.endswith(s) and len(s) == longest for s in f.suffixes)
    ]
    if len(matches) > 1:
        for fmt in matches:
            if fmt.sniff is not None and fmt.sniff(path):
                return fmt
        plain = [f for f in matches if f.sniff is None]
        return plain[0] if plain else matches[0]
    return matches[0]


def read_recording(
    path: str | Path,
    *,
    format: str | None = None,
    allow_pickle: bool = False,
    units: str | None = None,
    mapping: Mapping[str, str] | None = None,
) -> Recording:
    """Read a recording file.

    Args:
        path: The file.
        format: A name in :data:`RECORDING_FORMATS`; by default chosen by the file's extension.
        allow_pickle: Allow formats that unpickle (``npy``); unpickling can run arbitrary code.
        units: ``m``, ``cm`` or ``mm``: the length unit of the file's positions, overriding what
            the file says.
        mapping: Data body name → model body name, applied after reading (only the named bodies
            are renamed).

    Returns:
        The recording in metres, with ``meta["format"]`` set to the format's name.

    Raises:
        DataError: The file is missing, a directory, unreadable, corrupt or of an unknown format,
            its content is unusable, ``units`` is unknown, or ``mapping`` names a body the data
            lacks.
    """
    path = Path(path)
    if units is not None and units not in UNIT_SCALES:
        raise DataError(
            f"unknown length unit {units!r}; valid: {', '.join(UNIT_SCALES)}", path=path
        )
    try:
        if not path.exists():
            raise DataError("no such file", path=path)
        if path.is_dir():
            raise DataError("is a directory, expected a recording file", path=path)
        fmt = _resolve(path, format, RECORDING_FORMATS, "recording")
        recording = fmt.reader(path, allow_pickle=allow_pickle, units=units)
    except OSError as exc:
        raise DataError(f"cannot read the file: {exc.strerror or exc}", path=path) from exc
    recording.meta["format"] = fmt.name
    if mapping:
        recording = recording.rename(mapping)
    return recording


def write_recording(recording: Recording, path: str | Path, *, format: str | None = None) -> None:
    """Write a recording atomically (readers see the old file or the whole new one).

    Args:
        recording: What to write; poses are written in metres.
        path: The output file; missing parent directories are created.
        format: ``npz`` or ``csv`` (any registered format with a writer); by default chosen by
            the extension.

    Raises:
        DataError: An unknown or read-only format, a body name the format cannot hold, or the
            file cannot be written.
    """
    path = Path(path)
    writable = {name: f for name, f in RECORDING_FORMATS.items() if f.writer is not None}
    fmt = _resolve(path, format, writable, "writable recording")
    assert fmt.writer is not None
    try:
        fmt.writer(recording, path)
    except OSError as exc:
        raise DataError(f"cannot write the file: {exc.strerror or exc}", path=path) from exc


# --- npz / npy --------------------------------------------------------------------------------


def _from_mapping(
    arrays: Mapping[str, np.ndarray], path: Path, units: str | None, meta: dict
) -> Recording:
    """Build a recording from a key → array mapping of the npz/npy layout."""
    poses: dict[str, np.ndarray] = {}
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
                body=None if key in _RESERVED_KEYS else key,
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
        if array.dtype.kind not in "iuf":
            raise DataError(
                f"array {key!r} holds {array.dtype} values; expected numbers",
                path=path,
                body=None if key == "time" else key,
            )
        if key == "time":
            if array.ndim != 1:
                raise DataError(
                    f"key 'time' must be a (frames,) array; got shape {array.shape}", path=path
                )
            time = array
            continue
        if array.ndim != 3 or array.shape[1:] != (4, 4):
            raise DataError(
                f"array {key!r} has shape {array.shape}; a body's poses must be (frames, 4, 4) "
                "(the reserved keys are 'time' (frames,) and 'units')",
                path=path,
                body=key,
            )
        poses[key] = array
    return Recording.from_arrays(
        poses, time, source=path, units=units or file_units.strip().lower(), meta=meta
    )


def _read_npz(path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
    """Read the ``npz`` format (never unpickles, whatever ``allow_pickle`` says)."""
    # Open the file here: np.load leaks its own handle when the archive is corrupt.
    with path.open("rb") as handle:
        if handle.read(4) not in (b"PK\x03\x04", b"PK\x05\x06"):
            raise DataError("is not an npz archive (no zip signature at its start)", path=path)
        handle.seek(0)
        try:
            with np.load(handle, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
        except _CORRUPT_ERRORS as exc:
            raise DataError(
                f"cannot read as an npz archive ({type(exc).__name__}: {exc})", path=path
            ) from exc
    return _from_mapping(arrays, path, units, {})


def _read_npy(path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
    """Read the ``npy`` format: a pickled dict of arrays, only if pickles are allowed."""
    if not allow_pickle:
        raise DataError(
            "an .npy recording is a pickled dict, and unpickling can run arbitrary code; if you "
            "trust the file pass --allow-pickle (allow_pickle=True), or convert it to .npz",
            path=path,
        )
    data = path.read_bytes()
    if data[:4] in (b"PK\x03\x04", b"PK\x05\x06"):
        raise DataError("is an npz archive, not .npy; pass format='npz'", path=path)
    return _from_mapping(read_npy_dict(data, path), path, units, {})


def _write_npz(recording: Recording, path: Path) -> None:
    """Write the ``npz`` format: bodies, ``time`` if any, ``units`` = ``m``."""
    for name in recording.poses:
        if name in _RESERVED_KEYS:
            raise DataError(
                f"a body named {name!r} cannot be stored in npz (reserved key)",
                path=path,
                body=name,
            )
    arrays = {name: np.asarray(pose, dtype=np.float64) for name, pose in recording.poses.items()}
    if recording.time is not None:
        arrays["time"] = np.asarray(recording.time, dtype=np.float64)
    arrays["units"] = np.array("m")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            # np.savez(**arrays) would clash with body names such as "file"; write the zip here.
            with zipfile.ZipFile(handle, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
                for key, array in arrays.items():
                    with archive.open(key + ".npy", "w", force_zip64=True) as member:
                        np.lib.format.write_array(member, array, allow_pickle=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --- csv --------------------------------------------------------------------------------------


def _csv_error(path: Path, line: int, reason: str, body: str | None = None) -> DataError:
    return DataError(f"line {line}: {reason}", path=path, body=body)


def _parse_header(
    cells: list[str], path: Path, line: int
) -> tuple[bool, dict[str, dict[str, int]]]:
    """Whether there is a time column, and body → component → column index."""
    names = [cell.strip() for cell in cells]
    has_time = bool(names) and names[0].lower() == "time"
    bodies: dict[str, dict[str, int]] = {}
    seen: set[tuple[str, str]] = set()
    expected = "'time' (first) or '<body>.<" + "|".join(CSV_COMPONENTS) + ">'"
    for index, name in enumerate(names):
        if index == 0 and has_time:
            continue
        if name.lower() == "time":
            raise _csv_error(path, line, f"column {index + 1} 'time' must be the first column")
        body, dot, component = name.rpartition(".")
        component = component.lower()
        if not dot or component not in CSV_COMPONENTS:
            raise _csv_error(
                path,
                line,
                f"unknown column {index + 1} {name!r}; expected {expected} (the kinid wide "
                "CSV format)",
            )
        if not body:
            raise _csv_error(path, line, f"column {index + 1} {name!r} has no body name")
        if (body, component) in seen:
            raise _csv_error(path, line, f"column {name!r} appears twice", body=body)
        seen.add((body, component))
        bodies.setdefault(body, {})[component] = index
    for body, columns in bodies.items():
        lacking = [f"{body}.{c}" for c in CSV_COMPONENTS if c not in columns]
        if lacking:
            raise _csv_error(
                path,
                line,
                f"the body lacks column(s) {', '.join(lacking)}; each body needs "
                + ", ".join(f"{body}.{c}" for c in CSV_COMPONENTS),
                body=body,
            )
    if not bodies:
        raise _csv_error(path, line, f"the header names no body columns; expected {expected}")
    return has_time, bodies


def _parse_cell(cell: str, path: Path, line: int, column: str) -> float:
    """A cell's number; NaN for an empty or ``NaN`` cell (not tracked).

    Raises:
        DataError: Not a number, or infinite (``inf``, ``1e999``), naming line and column.
    """
    text = cell.strip()
    if not text or text.lower() == "nan":
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise _csv_error(
            path, line, f"column {column!r}: cannot read {text[:40]!r} as a number"
        ) from None
    if math.isinf(value):
        raise _csv_error(path, line, f"column {column!r}: {text[:40]!r} is not a finite number")
    return value


def _read_csv(path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
    """Read the kinid wide CSV format (see the module docstring)."""
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"is not UTF-8 text (byte {exc.start})", path=path) from None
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
    rows = csv.reader(io.StringIO("".join(lines[start:]), newline=""))
    header: list[str] | None = None
    has_time, bodies = False, {}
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
                has_time, bodies = _parse_header(cells, path, line)
                continue
            if len(cells) != len(header):
                raise _csv_error(
                    path, line, f"the row has {len(cells)} cells; the header has {len(header)}"
                )
            if has_time:
                stamp = _parse_cell(cells[0], path, line, "time")
                if not math.isfinite(stamp):
                    raise _csv_error(
                        path, line, f"time {cells[0].strip()!r} is not a finite number"
                    )
                stamps.append(stamp)
            row = []
            for body, columns in bodies.items():
                for component in CSV_COMPONENTS:
                    index = columns[component]
                    row.append(_parse_cell(cells[index], path, line, f"{body}.{component}"))
            values.append(row)
            row_lines.append(line)
    except csv.Error as exc:
        raise _csv_error(path, start + rows.line_num, f"malformed CSV ({exc})") from None
    if header is None:
        raise DataError("no header row (the file is empty or only comments)", path=path)
    if not values:
        raise DataError("no data rows after the header", path=path)
    table = np.array(values, dtype=np.float64).reshape(len(values), len(bodies), 7)
    poses: dict[str, np.ndarray] = {}
    for b, body in enumerate(bodies):
        block = table[:, b]  # (m, 7): x y z qw qx qy qz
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
    )


def _write_csv(recording: Recording, path: Path) -> None:
    """Write the kinid wide CSV format in metres."""
    for name in recording.poses:
        if not name or name != name.strip():
            raise DataError(
                "a CSV body name must be non-empty without surrounding whitespace",
                path=path,
                body=name,
            )
    header = ["time"] if recording.time is not None else []
    for name in recording.poses:
        header += [f"{name}.{c}" for c in CSV_COMPONENTS]
    buffer = io.StringIO()
    buffer.write("# kinid recording, wide CSV format (see kinid.recording.io)\n# units: m\n")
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
        writer.writerow(row)
    atomic_write_text(path, buffer.getvalue())


register_recording_format(
    RecordingFormat(
        "npz",
        (".npz",),
        _read_npz,
        "NumPy archive: one (frames, 4, 4) array per body, optional 'time' and 'units'",
        writer=_write_npz,
    )
)
register_recording_format(
    RecordingFormat(
        "npy",
        (".npy",),
        _read_npy,
        "pickled dict of (frames, 4, 4) arrays (np.save); needs allow_pickle",
    )
)
register_recording_format(
    RecordingFormat(
        "csv",
        (".csv",),
        _read_csv,
        "kinid wide CSV: time, then <body>.x,y,z,qw,qx,qy,qz per body",
        writer=_write_csv,
    )
)
from kinid.recording.formats import c3d, motive, testbench_csv  # noqa: E402, F401 -- registers these formats
