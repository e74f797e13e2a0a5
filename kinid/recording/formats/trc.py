"""OpenSim ``.trc`` marker files (format ``trc``): every marker a point measurement.

A TRC file is tab-separated text::

    PathFileType  4  (X/Y/Z)  walk.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  ...
    100  100  300  3  mm  100  1  ...
    Frame#  Time  thigh:T1  <tab>  <tab>  thigh:T2 ...
            X1  Y1  Z1  X2  Y2  Z2 ...
    <blank line, optional>
    1  0.000  12.1  ...

The third line's values go with the second line's keys; ``NumFrames``, ``NumMarkers`` and
``Units`` (``mm``, ``cm``, ``m``, also spelled out; ``units=`` overrides it) are required and
checked against the data. Time stamps come from the ``Time`` column. A blank (or ``NaN``) cell
is a gap, and so is a row that stops early; a marker with any coordinate missing is missing in
that frame. Each marker becomes a position-only body of the recording, assigned to its segment
as :mod:`kinid.recording.formats.c3d_markers` says (``SEGMENT:MARKER`` labels, a sidecar, or
``--map``). ``meta`` holds ``frame_rate`` (``DataRate``), ``marker_count``, ``marker_source``
and ``unused_markers``.

:func:`write_trc` writes a recording's point bodies (not its poses, which a TRC cannot hold) in
millimetres, gaps as blank cells; reading it back gives the same points to the written
precision (micrometres).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from kinid.atomic import atomic_write_text
from kinid.errors import DataError
from kinid.recording.formats.c3d_markers import marker_recording
from kinid.recording.recording import Recording
from kinid.recording.units import resolve_unit

__all__ = ["read_trc", "write_trc", "sniff_trc"]

_REQUIRED = ("NumFrames", "NumMarkers", "Units")


def sniff_trc(path: Path) -> bool:
    """Whether the file starts with ``PathFileType``."""
    try:
        with path.open("rb") as handle:
            return handle.read(12).lstrip(b"\xef\xbb\xbf").startswith(b"PathFileType")
    except OSError:
        return False


def _lines(path: Path) -> list[str]:
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"is not UTF-8 text (byte {exc.start})", path=path) from None
    return text.splitlines()


def _header(lines: list[str], path: Path) -> dict[str, str]:
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise DataError(
            "not a TRC file: it must start with a PathFileType line, the header keys and values, "
            "the marker names and the X1 Y1 Z1 row",
            path=path,
        )
    keys = [k.strip() for k in lines[1].split("\t")]
    values = [v.strip() for v in lines[2].split("\t")]
    header = dict(zip(keys, values, strict=False))
    lacking = [k for k in _REQUIRED if not header.get(k)]
    if lacking:
        raise DataError(
            f"the header (line 2-3) lacks {', '.join(lacking)}; it must give "
            + ", ".join(_REQUIRED),
            path=path,
        )
    return header


def _count(header: dict[str, str], key: str, path: Path) -> int:
    try:
        value = int(float(header[key]))
    except ValueError:
        raise DataError(f"header {key} {header[key]!r} is not a number", path=path) from None
    return value


def _cell(text: str) -> float:
    text = text.strip()
    return math.nan if not text else float(text)


def read_trc(path: str | Path, units: str | None = None) -> Recording:
    """Read an OpenSim TRC file into point bodies (see the module docstring).

    Raises:
        DataError: The file is missing, not UTF-8, not TRC, lacks a header value, its
            ``NumMarkers`` or ``NumFrames`` disagrees with the marker row or the data rows, a
            cell is not a number, its unit is unknown, or the marker assignment is invalid.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError("no such file" if not path.exists() else "is not a file", path=path)
    lines = _lines(path)
    header = _header(lines, path)
    names = lines[3].split("\t")
    if len(names) < 2 or names[0].strip() != "Frame#" or names[1].strip() != "Time":
        raise DataError("line 4 must start with Frame# and Time, then the marker names", path=path)
    labels = [n.strip() for n in names[2:] if n.strip()]
    n_markers, n_frames = _count(header, "NumMarkers", path), _count(header, "NumFrames", path)
    if n_markers != len(labels):
        raise DataError(
            f"the header says NumMarkers {n_markers} but line 4 names {len(labels)} markers "
            f"({', '.join(labels) or 'none'})",
            path=path,
        )
    rows = [(k + 1, line) for k, line in enumerate(lines[5:], start=5) if line.strip()]
    if len(rows) != n_frames:
        raise DataError(
            f"the header says NumFrames {n_frames} but the file has {len(rows)} data rows",
            path=path,
        )
    points = np.full((n_frames, n_markers, 3), np.nan)
    time = np.empty(n_frames)
    for f, (number, line) in enumerate(rows):
        cells = line.split("\t")
        if len(cells) > 2 + 3 * n_markers and any(c.strip() for c in cells[2 + 3 * n_markers :]):
            raise DataError(
                f"line {number} has {len(cells) - 2} coordinate cells; {n_markers} markers "
                f"need {3 * n_markers}",
                path=path,
            )
        try:
            time[f] = float(cells[1]) if len(cells) > 1 else math.nan
            values = [_cell(c) for c in cells[2 : 2 + 3 * n_markers]]
        except ValueError:
            raise DataError(f"line {number}: a cell is not a number", path=path) from None
        points[f].reshape(-1)[: len(values)] = values
    if not np.isfinite(time).all():
        raise DataError("a row has no Time", path=path)
    unit = resolve_unit(units, header["Units"], "Units", path)
    rate = None
    try:
        rate = float(header.get("DataRate", "")) or None
    except ValueError:
        rate = None
    meta = {"format": "trc", "frame_rate": rate, "marker_count": n_markers}
    return marker_recording(labels, points, time, unit, path, meta)


def write_trc(recording: Recording, path: str | Path) -> None:
    """Write a recording's point bodies as a TRC file in millimetres (see the module docstring).

    Raises:
        DataError: The recording has no point bodies, or has pose bodies (a TRC holds markers
            only; lists them).
    """
    path = Path(path)
    if recording.poses:
        raise DataError(
            "a TRC file holds markers only; the recording has pose-tracked bodies: "
            + ", ".join(recording.poses),
            path=path,
        )
    if not recording.points:
        raise DataError("the recording has no markers (point bodies) to write", path=path)
    names = list(recording.points)
    frames = recording.n_frames
    time = recording.time if recording.time is not None else np.arange(frames, dtype=float)
    rate = recording.rate() or 0.0
    head = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames",
        f"{rate:.6g}\t{rate:.6g}\t{frames}\t{len(names)}\tmm\t{rate:.6g}\t1\t{frames}",
        "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in names).rstrip("\t"),
        "\t\t" + "\t".join(f"X{k}\tY{k}\tZ{k}" for k in range(1, len(names) + 1)),
        "",
    ]
    stacked = np.stack([recording.points[n] for n in names], axis=1) * 1e3  # (m, n, 3) mm
    body = []
    for f in range(frames):
        cells = ["" if math.isnan(v) else f"{v:.6f}" for v in stacked[f].reshape(-1)]
        body.append(f"{f + 1}\t{time[f]:.9g}\t" + "\t".join(cells))
    atomic_write_text(path, "\n".join(head + body) + "\n")
