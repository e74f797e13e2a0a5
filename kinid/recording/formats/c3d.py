"""Reader for C3D marker files (format ``c3d``): rigid-body poses from marker clusters.

A C3D file holds 3-D marker trajectories, not poses. This reader (which needs the optional
``ezc3d`` package: ``pip install ezc3d``) groups the markers into *segments* (rigid clusters of at
least three markers each) and fits, in every frame, the rigid motion that carries the segment's
reference marker coordinates onto the measured ones (least squares, Kabsch/Umeyama without
scaling). Each segment becomes one recording body; its pose maps segment coordinates to world
coordinates (``p_world = R p_segment + t``).

Cluster definition
------------------
Which markers form which segment comes from, in this order:

1. the ``clusters`` argument of :func:`read_c3d` (a dict or the path of a JSON file);
2. a *sidecar* JSON file next to the C3D file: for ``walk.c3d`` either ``walk.clusters.json`` or
   ``walk_clusters.json`` (both existing is an error; :data:`SIDECAR_SUFFIXES`). This is the
   only way to give a definition through :func:`kinid.read_recording` and the CLI;
3. else the marker labels: every label of the form ``SEGMENT:MARKER`` (split at its *last*
   colon, as Vicon and Motive prefix marker names) puts the marker in segment ``SEGMENT``;
   labels without a colon are ignored. Underscores are *not* split (``L_ASIS`` is one name).
   Note that a Vicon ``Subject:Marker`` prefix names a whole subject, not one rigid segment;
   such files need a cluster definition. A file with no colon label and no definition is an
   error.

The JSON (or dict) looks like this::

    {
      "segments": {"femur": ["FEM1", "FEM2", "FEM3", "FEM4"], "tibia": ["TIB1", "TIB2", "TIB3"]},
      "reference": {"femur": {"FEM1": [60.0, 0.0, 5.0], "FEM2": [0.0, 80.0, 0.0], ...}}
    }

- ``segments`` (required): segment name → its marker labels (as in the file, compared after
  stripping surrounding spaces): at least three distinct labels, and a label in one segment only.
- ``reference`` (optional, per segment): the coordinates ``[x, y, z]`` of each of the segment's
  markers (all of them) in the segment frame, in the length unit of the file's numbers (the
  ``POINT:UNITS`` of the file, or ``units=`` when given). The recovered pose is then the pose of
  exactly that frame.
- Without a reference a segment's frame is defined by the **first frame in which all of its
  markers are visible**: the origin at the markers' centroid in that frame and the axes parallel
  to the world axes in that frame (so the pose is ``R = I``, ``t = centroid`` there). Its marker
  coordinates in that frame are the reference for every other frame. A segment never fully
  visible then is an error (give a ``reference``). ``meta["reference_frames"]`` says which frame
  each segment used (None where a reference was given).

Poses per frame
---------------
- A marker is missing in a frame when a coordinate is NaN (ezc3d turns C3D gaps, points with a
  negative residual, into NaN), its residual is negative, or all three coordinates are exactly 0
  (how several exporters write gaps).
- The pose is fitted on the visible markers of the segment. With fewer than three visible, or
  with the visible ones (nearly) collinear in the reference (their spread across the best line
  below :data:`COLLINEAR_TOLERANCE` times their spread along it), the segment is missing (NaN)
  in that frame. A best fit that would be a reflection is corrected to the best proper rotation.
  A segment never reconstructed is left out and listed in ``meta["untracked_bodies"]``.
- Time stamps are ``frame index / POINT:RATE`` (seconds, 0 at the file's first frame).
- Length unit: ``POINT:UNITS`` (``mm``, ``cm``, ``m``; also spelled out); ``units=`` overrides
  it, and a file without a usable ``POINT:UNITS`` needs ``units=``.

``meta`` holds ``frame_rate`` (Hz), ``marker_count`` (markers in the file), ``segments`` (segment
→ marker labels), ``cluster_source`` (the JSON file, ``"argument"`` or ``"labels"``),
``reference_frames``, ``rms_residual_mm`` (segment → mean over reconstructed frames of the RMS
distance between fitted and measured markers, in mm; a large value means the cluster is not rigid
or mislabelled), ``reconstructed_fraction`` (segment → share of frames with a pose) and
``unused_markers`` (file markers in no segment).

Errors (:class:`kinid.DataError`, naming the C3D or JSON file and the segment): ezc3d missing, a
file that is not C3D or is damaged or truncated, no 3-D points, a cluster marker the file lacks
(listing the file's markers), a label the file holds twice, a segment with fewer than three
markers, collinear reference markers, invalid JSON or a definition of the wrong shape.

ezc3d trusts the file's header and parameter section, and several kinds of damage there crash it
(a segmentation fault, not an exception). So before ezc3d sees a file, its header and every
parameter record are checked (records inside the section, known data types, at most 7
dimensions, unique groups, the counts ezc3d reads being numbers, the data section after the
parameters, the frames the header claims fitting the file's size); a file that fails is refused
as damaged, naming the record and its byte offset.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from kinid.errors import DataError
from kinid.recording.io import RecordingFormat, register_recording_format
from kinid.recording.recording import UNIT_SCALES, Recording, resolve_unit

__all__ = [
    "C3D_LENGTH_UNITS",
    "COLLINEAR_TOLERANCE",
    "SIDECAR_SUFFIXES",
    "fit_cluster_poses",
    "read_c3d",
]

C3D_LENGTH_UNITS: dict[str, str] = {
    "mm": "mm",
    "millimeter": "mm",
    "millimeters": "mm",
    "millimetre": "mm",
    "millimetres": "mm",
    "cm": "cm",
    "centimeter": "cm",
    "centimeters": "cm",
    "centimetre": "cm",
    "centimetres": "cm",
    "m": "m",
    "meter": "m",
    "meters": "m",
    "metre": "m",
    "metres": "m",
}
"""``POINT:UNITS`` values (lower case, stripped) → kinid unit names."""

COLLINEAR_TOLERANCE = 1e-2
"""Visible markers whose RMS spread across their best-fit line is below this fraction of their
RMS spread along it are collinear: the rotation about that line is undetermined."""

SIDECAR_SUFFIXES = (".clusters.json", "_clusters.json")
"""Endings that, appended to a C3D file's stem, name its cluster-definition sidecar."""

_DEFINITION_KEYS = ("segments", "reference")
_MAX_LISTED = 60
_PARAMETER_TYPES = (-1, 1, 2, 4)  # char, byte, 16-bit integer, float
_MAX_DIMENSIONS = 7  # the C3D specification's limit
_PROCESSORS = (84, 85, 86)  # Intel, DEC, MIPS
_NUMERIC_PARAMETERS = frozenset(
    {
        "POINT:USED",
        "POINT:SCALE",
        "POINT:RATE",
        "POINT:DATA_START",
        "POINT:FRAMES",
        "ANALOG:USED",
        "ANALOG:GEN_SCALE",
        "ANALOG:RATE",
        "FORCE_PLATFORM:USED",
        "ROTATION:USED",
        "ROTATION:DATA_START",
        "ROTATION:RATE",
        "ROTATION:RATIO",
    }
)
"""Parameters ezc3d reads as a number: text or an empty array in one crashes it."""

ClusterSpec = dict[str, tuple[list[str], np.ndarray | None]]
"""Segment → (marker labels, ``(n, 3)`` reference coordinates or None)."""


# --- pose fitting -----------------------------------------------------------------------------


def fit_cluster_poses(
    reference: np.ndarray, points: np.ndarray, visible: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid poses of one marker cluster in every frame (Kabsch, no scaling).

    Args:
        reference: ``(n, 3)`` marker coordinates in the segment frame.
        points: ``(m, n, 3)`` measured marker positions (world frame), same unit.
        visible: ``(m, n)`` bool, the markers to use per frame; by default those with finite
            coordinates.

    Returns:
        ``(m, 4, 4)`` poses with ``points ≈ R reference + t`` (NaN where fewer than three
        markers are visible or they are collinear in the reference) and ``(m,)`` RMS residuals
        over the visible markers (NaN where the pose is).
    """
    reference = np.asarray(reference, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    if visible is None:
        visible = np.isfinite(points).all(axis=2)
    visible = np.asarray(visible, dtype=bool) & np.isfinite(points).all(axis=2)
    weight = visible.astype(np.float64)  # (m, n)
    count = weight.sum(axis=1)  # (m,)
    safe = np.maximum(count, 1.0)[:, None]
    measured = np.where(visible[..., None], points, 0.0)  # (m, n, 3)
    p_mean = (weight[..., None] * measured).sum(axis=1) / safe  # (m, 3)
    q_mean = weight @ reference / safe  # (m, 3)
    dq = (reference[None] - q_mean[:, None]) * weight[..., None]  # (m, n, 3)
    dp = (measured - p_mean[:, None]) * weight[..., None]
    # Degeneracy from the known reference geometry of the visible subset.
    spread = np.linalg.eigvalsh(np.einsum("fni,fnj->fij", dq, dq))  # (m, 3) ascending
    ok = (count >= 3) & (spread[:, 2] > 0) & (spread[:, 1] > COLLINEAR_TOLERANCE**2 * spread[:, 2])
    cross = np.einsum("fni,fnj->fij", dq, dp)  # (m, 3, 3) = Σ (q - q̄)(p - p̄)ᵀ
    u, _, vt = np.linalg.svd(cross)
    v = np.swapaxes(vt, 1, 2)
    ut = np.swapaxes(u, 1, 2)
    sign = np.where(np.linalg.det(v) * np.linalg.det(u) < 0, -1.0, 1.0)  # det(V Uᵀ)
    v[:, :, 2] *= sign[:, None]
    rotation = v @ ut  # (m, 3, 3)
    translation = p_mean - np.einsum("fij,fj->fi", rotation, q_mean)
    fitted = np.einsum("fij,nj->fni", rotation, reference) + translation[:, None]
    error = ((fitted - measured) ** 2).sum(axis=2) * weight
    rms = np.sqrt(error.sum(axis=1) / safe[:, 0])
    poses = np.zeros((len(points), 4, 4))
    poses[:, :3, :3] = rotation
    poses[:, :3, 3] = translation
    poses[:, 3, 3] = 1.0
    poses[~ok] = np.nan
    rms[~ok] = np.nan
    return poses, rms


# --- cluster definitions ----------------------------------------------------------------------


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _parse_definition(data: object, where: Path) -> ClusterSpec:
    """Validate a ``{"segments": ..., "reference": ...}`` definition; ``where`` names it."""
    shape = '{"segments": {"<segment>": ["<marker>", ...]}, "reference": {...}}'
    if not isinstance(data, Mapping):
        raise DataError(
            f"the cluster definition must be a JSON object {shape}; got {type(data).__name__}",
            path=where,
        )
    unknown = [str(key) for key in data if key not in _DEFINITION_KEYS]
    if unknown:
        raise DataError(
            f"unknown cluster-definition key(s) {', '.join(map(repr, unknown))}; valid keys: "
            + ", ".join(_DEFINITION_KEYS),
            path=where,
        )
    segments = data.get("segments")
    if not isinstance(segments, Mapping) or not segments:
        raise DataError(
            f"the cluster definition needs a non-empty 'segments' object: {shape}", path=where
        )
    spec: ClusterSpec = {}
    owner: dict[str, str] = {}
    for name, markers in segments.items():
        name = str(name)
        if not isinstance(markers, list) or not all(isinstance(m, str) for m in markers):
            raise DataError(
                "a segment's markers must be a list of marker labels (strings)",
                path=where,
                body=name,
            )
        labels = [m.strip() for m in markers]
        if len(set(labels)) != len(labels):
            twice = sorted({m for m in labels if labels.count(m) > 1})
            raise DataError(f"marker(s) listed twice: {', '.join(twice)}", path=where, body=name)
        if len(labels) < 3:
            raise DataError(
                f"the segment has {len(labels)} marker(s) ({', '.join(labels) or 'none'}); a "
                "rigid-body pose needs at least 3 non-collinear markers",
                path=where,
                body=name,
            )
        for label in labels:
            if label in owner:
                raise DataError(
                    f"marker {label!r} is also in segment {owner[label]!r}; a marker belongs to "
                    "one segment",
                    path=where,
                    body=name,
                )
            owner[label] = name
        spec[name] = (labels, None)
    references = data.get("reference", {})
    if not isinstance(references, Mapping):
        raise DataError("'reference' must be an object: segment → {marker: [x, y, z]}", path=where)
    for name, coordinates in references.items():
        name = str(name)
        if name not in spec:
            raise DataError(
                f"'reference' names segment {name!r}, which 'segments' lacks; segments: "
                + ", ".join(spec),
                path=where,
            )
        labels = spec[name][0]
        if not isinstance(coordinates, Mapping):
            raise DataError(
                "a segment's reference must be an object {marker: [x, y, z]}",
                path=where,
                body=name,
            )
        keys = [str(k).strip() for k in coordinates]
        lacking = [m for m in labels if m not in keys]
        extra = [k for k in keys if k not in labels]
        if lacking or extra:
            raise DataError(
                "the reference must give exactly the segment's markers "
                f"({', '.join(labels)}); "
                + "; ".join(
                    part
                    for part in (
                        f"lacking {', '.join(lacking)}" if lacking else "",
                        f"not in the segment: {', '.join(extra)}" if extra else "",
                    )
                    if part
                ),
                path=where,
                body=name,
            )
        by_label = {str(k).strip(): v for k, v in coordinates.items()}
        rows = []
        for label in labels:
            xyz = by_label[label]
            if (
                not isinstance(xyz, list)
                or len(xyz) != 3
                or not all(_is_number(c) and math.isfinite(c) for c in xyz)
            ):
                raise DataError(
                    f"the reference of marker {label!r} must be [x, y, z], three finite "
                    f"numbers; got {json.dumps(xyz)[:60]}",
                    path=where,
                    body=name,
                )
            rows.append([float(c) for c in xyz])
        reference = np.array(rows)
        _check_not_collinear(reference, where, name, "the reference markers")
        spec[name] = (labels, reference)
    return spec


def _check_not_collinear(reference: np.ndarray, where: Path, segment: str, what: str) -> None:
    centred = reference - reference.mean(axis=0)
    spread = np.linalg.eigvalsh(centred.T @ centred)
    if not (spread[2] > 0 and spread[1] > COLLINEAR_TOLERANCE**2 * spread[2]):
        raise DataError(
            f"{what} are collinear (or coincide); a rigid-body pose needs at least 3 "
            "non-collinear markers",
            path=where,
            body=segment,
        )


def _load_definition_file(path: Path) -> object:
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError:
        raise DataError("no such cluster-definition file", path=path) from None
    except IsADirectoryError:
        raise DataError(
            "is a directory, expected a cluster-definition JSON file", path=path
        ) from None
    except OSError as exc:
        raise DataError(f"cannot read the file: {exc.strerror or exc}", path=path) from exc
    except UnicodeDecodeError as exc:
        raise DataError(f"is not UTF-8 text (byte {exc.start})", path=path) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(
            f"line {exc.lineno} column {exc.colno}: not valid JSON ({exc.msg})", path=path
        ) from None


def _sidecar(path: Path) -> Path | None:
    found = [path.with_name(path.stem + s) for s in SIDECAR_SUFFIXES]
    found = [p for p in found if p.is_file()]
    if len(found) > 1:
        raise DataError(
            f"two cluster-definition sidecars: {found[0].name} and {found[1].name}; keep one",
            path=path,
        )
    return found[0] if found else None


def _listing(labels: list[str]) -> str:
    shown = ", ".join(repr(label) for label in labels[:_MAX_LISTED]) or "(none)"
    more = len(labels) - _MAX_LISTED
    return shown + (f", ... ({more} more)" if more > 0 else "")


def _from_labels(labels: list[str], path: Path) -> ClusterSpec:
    groups: dict[str, list[str]] = {}
    for label in labels:
        segment, colon, marker = label.rpartition(":")
        if colon and segment.strip() and marker.strip():
            groups.setdefault(segment.strip(), []).append(label)
    if not groups:
        raise DataError(
            "no cluster definition: no sidecar ("
            + " or ".join(path.stem + s for s in SIDECAR_SUFFIXES)
            + ") next to the file and no marker label of the form SEGMENT:MARKER; write a "
            'sidecar {"segments": {"<segment>": ["<marker>", ...]}}; markers in the file: '
            + _listing(labels),
            path=path,
        )
    for segment, members in groups.items():
        if len(members) < 3:
            raise DataError(
                f"the segment (from the marker labels SEGMENT:MARKER) has {len(members)} "
                f"marker(s) ({', '.join(members)}); a rigid-body pose needs at least 3; give a "
                "cluster definition (sidecar JSON) instead",
                path=path,
                body=segment,
            )
    return {segment: (members, None) for segment, members in groups.items()}


# --- the C3D file -----------------------------------------------------------------------------


def _value(parameters: Mapping[str, Any], name: str) -> Any:
    entry = parameters.get(name)
    return None if entry is None else entry.get("value")


def _check_parameters(section: bytes, base: int, big_endian: bool, path: Path) -> int:
    """Walk the parameter records of a C3D file and refuse a damaged layout; where they end.

    ezc3d trusts these records (a dimension count above 127, text without dimensions, a
    description running into the next record, two groups of one number or an empty
    ``ROTATION:RATIO`` crash it), so every record must lie inside the parameter section, with a
    known data type, at most :data:`_MAX_DIMENSIONS` dimensions (text at least one) and its
    data and description ending before the next record; group numbers and names must be
    unique, every parameter's group must exist, a parameter name must be unique in its group
    (ezc3d refuses these last three itself), and the parameters ezc3d reads as numbers
    (:data:`_NUMERIC_PARAMETERS`) must hold at least one number.

    Returns:
        The offset in ``section`` just past the last record.
    """
    word = ">h" if big_endian else "<h"
    groups: dict[int, str] = {}
    parameters: dict[tuple[int, str], tuple[int, int, str]] = {}  # → (type, values, where)
    position, index, end = 4, 0, 4
    while True:
        if position + 2 > len(section):
            break
        length = abs(struct.unpack_from("b", section, position)[0])
        if length == 0:
            break  # the end marker
        index += 1
        group = struct.unpack_from("b", section, position + 1)[0]
        offset_at = position + 2 + length
        if offset_at + 3 > len(section):
            raise _overrun(section, path)
        name = section[position + 2 : offset_at].decode("ascii", errors="replace").upper()
        where = f"parameter record {index} ({name!r}, byte {base + position})"
        step = struct.unpack_from(word, section, offset_at)[0]
        end = offset_at + 2
        if group == 0:
            raise DataError(f"{where}: group number 0; a damaged file", path=path)
        if group > 0:  # a parameter of group `group`
            if end + 2 > len(section):
                raise _overrun(section, path)
            kind, dims = struct.unpack_from("b", section, end)[0], section[end + 1]
            if kind not in _PARAMETER_TYPES:
                raise DataError(
                    f"{where}: unknown data type {kind} (valid: -1, 1, 2, 4); a damaged file",
                    path=path,
                )
            if dims > _MAX_DIMENSIONS or (kind == -1 and dims == 0):
                raise DataError(
                    f"{where}: {dims} dimensions (at most {_MAX_DIMENSIONS}, at least 1 for "
                    "text); a damaged file",
                    path=path,
                )
            end += 2 + dims
            if end > len(section):
                raise _overrun(section, path)
            values = math.prod(section[end - dims : end])
            end += abs(kind) * values
            if (group, name) in parameters:
                raise DataError(f"{where}: a second parameter {name!r} in its group", path=path)
            parameters[(group, name)] = (kind, values, where)
        else:
            if -group in groups or name in groups.values():
                raise DataError(
                    f"{where}: a second group numbered {-group} or named {name!r}; a damaged file",
                    path=path,
                )
            groups[-group] = name
        if end >= len(section):
            raise _overrun(section, path)
        end += 1 + section[end]  # the description
        if end > len(section):
            raise _overrun(section, path)
        if step == 0:
            break  # the last record
        if offset_at + step < end:
            raise DataError(
                f"{where}: the next record starts at byte {base + offset_at + step}, inside this "
                f"one (which ends at byte {base + end}); a damaged file",
                path=path,
            )
        position = offset_at + step
    for (group, name), (kind, values, where) in parameters.items():
        if group not in groups:
            raise DataError(f"{where}: its group {group} is not defined; a damaged file", path=path)
        qualified = f"{groups[group]}:{name}"
        if qualified in _NUMERIC_PARAMETERS and (kind == -1 or values == 0):
            raise DataError(
                f"{where}: {qualified} must hold a number; got "
                + ("text" if kind == -1 else "no value")
                + "; a damaged file",
                path=path,
            )
    return end


def _overrun(section: bytes, path: Path) -> DataError:
    return DataError(
        f"the parameter records run past the end of the parameter section ({len(section)} "
        "bytes); a damaged or truncated file",
        path=path,
    )


def _check_layout(path: Path) -> tuple[int, int]:
    """Check the header and parameter section before ezc3d reads them; the header frame range.

    Raises:
        DataError: Not C3D (no signature, no parameter section), a damaged parameter section,
            a data section that starts inside the parameters, or a frame count the file's size
            cannot hold.
    """
    size = path.stat().st_size
    with path.open("rb") as handle:
        head = handle.read(512)
        section = b""
        if len(head) == 512 and head[0] >= 2:
            handle.seek((head[0] - 1) * 512)
            section = handle.read(4)
            if len(section) == 4 and section[2] > 0:
                handle.seek((head[0] - 1) * 512)
                section = handle.read(section[2] * 512)
    if len(head) < 512 or head[1] != 0x50 or len(section) < 4:
        raise DataError(
            "is not a C3D file (its 512-byte header lacks the C3D signature 0x50 in byte 2, or "
            "its parameter section is missing)",
            path=path,
        )
    processor = section[3]
    if processor not in _PROCESSORS:
        raise DataError(
            f"unknown processor type {processor} in the parameter section (valid: 84 Intel, "
            "85 DEC, 86 MIPS); a damaged file",
            path=path,
        )
    big_endian = processor == 86
    if section[2] == 0:
        raise DataError("the parameter section is empty (0 blocks); a damaged file", path=path)
    records_end = _check_parameters(section, (head[0] - 1) * 512, big_endian, path)
    # The frame range as the file's header says (ezc3d adapts its own copy to what it read).
    points, analogs, first, last = struct.unpack_from(">HHHH" if big_endian else "<HHHH", head, 2)
    data_block = struct.unpack_from(">H" if big_endian else "<H", head, 16)[0]
    records_end += (head[0] - 1) * 512  # a byte offset in the file
    if (data_block - 1) * 512 < records_end:
        raise DataError(
            f"the header puts the data section at block {data_block} (byte "
            f"{max(0, data_block - 1) * 512}), inside the header or the parameters (which end at "
            f"byte {records_end}); a damaged file",
            path=path,
        )
    # Bytes per frame, at least: 16-bit integers unless the scale factor is negative (floats).
    sign_byte = {84: 3, 85: 1, 86: 0}[processor]
    value_size = 4 if head[12 + sign_byte] & 0x80 else 2
    frame_bytes = (4 * points + analogs) * value_size
    if last < 0xFFFF and last >= first and frame_bytes:
        held = max(0, size - (data_block - 1) * 512) // frame_bytes
        expected = last - first + 1
        if held < expected:
            raise DataError(
                f"the header says {expected} frames but the file holds only {held} (a "
                "truncated file?)",
                path=path,
            )
    return first, last


def _load_c3d(path: Path) -> tuple[list[str], np.ndarray, float | None, str | None]:
    """Labels, ``(frames, markers, 3)`` positions (NaN where missing), rate, POINT:UNITS."""
    try:
        import ezc3d
    except ImportError as exc:
        raise DataError(
            "reading C3D files needs the ezc3d package, which is not installed: pip install ezc3d",
            path=path,
        ) from exc
    first, last = _check_layout(path)
    try:
        c3d = ezc3d.c3d(str(path))
        point = c3d["parameters"]["POINT"]
        raw = np.asarray(c3d["data"]["points"], dtype=np.float64)  # (4, markers, frames)
        residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=np.float64)
        header = c3d["header"]["points"]
    except Exception as exc:  # ezc3d raises OSError, RuntimeError, ValueError, ...
        raise DataError(
            f"cannot read as a C3D file ({type(exc).__name__}: {exc}); damaged or not C3D?",
            path=path,
        ) from exc
    if raw.ndim != 3 or raw.shape[0] < 3 or raw.shape[1] == 0 or raw.shape[2] == 0:
        raise DataError(f"the file has no 3-D marker data (points of shape {raw.shape})", path=path)
    n_markers, n_frames = raw.shape[1], raw.shape[2]
    expected = last - first + 1
    if last < 0xFFFF and n_frames < expected:  # a longer file keeps its count elsewhere
        raise DataError(
            f"the header says {expected} frames but only {n_frames} could be read (a truncated "
            "file?)",
            path=path,
        )
    labels: list[str] = []
    for key in ["LABELS", *(f"LABELS{k}" for k in range(2, 100))]:
        value = _value(point, key)
        if value is None or len(labels) >= n_markers:
            break
        labels.extend(str(label).strip() for label in value)
    labels = (labels + [""] * n_markers)[:n_markers]
    points = np.moveaxis(raw[:3], (0, 1, 2), (2, 1, 0))  # (frames, markers, 3)
    missing = ~np.isfinite(points).all(axis=2) | (points == 0).all(axis=2)
    if residuals.shape == (1, n_markers, n_frames):
        missing |= residuals[0].T < 0
    points = np.where(missing[..., None], np.nan, points)
    rate_value = _value(point, "RATE")
    rate = float(np.ravel(rate_value)[0]) if rate_value is not None and len(rate_value) else None
    if rate is None or not math.isfinite(rate) or rate <= 0:
        header_rate = float(header.get("frame_rate", 0.0))
        rate = header_rate if math.isfinite(header_rate) and header_rate > 0 else None
    units_value = _value(point, "UNITS")
    unit = None
    if units_value is not None and len(units_value):
        unit = str(np.ravel(units_value)[0]).strip()
    return labels, points, rate, unit


def _file_units(found: str | None, units: str | None, path: Path) -> str:
    return resolve_unit(units, found or None, C3D_LENGTH_UNITS, "POINT:UNITS", path)


def read_c3d(
    path: str | Path,
    clusters: Mapping[str, Any] | str | Path | None = None,
    units: str | None = None,
) -> Recording:
    """Read a C3D marker file into segment poses (see the module docstring).

    Args:
        path: The ``.c3d`` file.
        clusters: The cluster definition: a dict ``{"segments": ..., "reference": ...}`` or the
            path of such a JSON file. By default the sidecar ``<stem>.clusters.json`` (or
            ``<stem>_clusters.json``), else the ``SEGMENT:MARKER`` labels.
        units: ``m``, ``cm`` or ``mm``, overriding the file's ``POINT:UNITS``.

    Returns:
        The recording in metres, one body per segment, with time stamps when the file has a
        rate and ``meta`` as the module docstring lists.

    Raises:
        DataError: ezc3d is not installed, the file is missing, not C3D, damaged or truncated, its
            unit is unknown, or the cluster definition is invalid or does not fit the file.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError("no such file" if not path.exists() else "is not a file", path=path)
    labels, points, rate, found_unit = _load_c3d(path)
    unit = _file_units(found_unit, units, path)
    if clusters is None:
        sidecar = _sidecar(path)
        if sidecar is None:
            spec, source = _from_labels(labels, path), "labels"
        else:
            spec = _parse_definition(_load_definition_file(sidecar), sidecar)
            source = str(sidecar)
    elif isinstance(clusters, Mapping):
        spec, source = _parse_definition(clusters, path), "argument"
    else:
        definition = Path(clusters)
        spec = _parse_definition(_load_definition_file(definition), definition)
        source = str(definition)
    index: dict[str, int] = {}
    twice: set[str] = set()
    for k, label in enumerate(labels):
        if label in index:
            twice.add(label)
        index[label] = k
    scale_mm = UNIT_SCALES[unit] * 1e3
    poses: dict[str, np.ndarray] = {}
    meta: dict[str, Any] = {
        "format": "c3d",
        "frame_rate": rate,
        "marker_count": len(labels),
        "segments": {name: list(markers) for name, (markers, _) in spec.items()},
        "cluster_source": source,
        "reference_frames": {},
        "rms_residual_mm": {},
        "reconstructed_fraction": {},
    }
    untracked: list[str] = []
    for name, (markers, reference) in spec.items():
        absent = [m for m in markers if m not in index]
        if absent:
            raise DataError(
                f"cluster marker(s) {', '.join(map(repr, absent))} are not in the file; its "
                f"markers: {_listing(labels)}",
                path=path,
                body=name,
            )
        doubled = [m for m in markers if m in twice]
        if doubled:
            raise DataError(
                f"the file holds marker label(s) {', '.join(map(repr, doubled))} more than once",
                path=path,
                body=name,
            )
        track = points[:, [index[m] for m in markers]]  # (frames, n, 3)
        visible = np.isfinite(track).all(axis=2)
        frame = None
        if reference is None:
            complete = np.flatnonzero(visible.all(axis=1))
            if complete.size == 0:
                raise DataError(
                    f"no frame shows all {len(markers)} markers of the segment "
                    f"({', '.join(markers)}), so its frame cannot be defined from the data; give "
                    "its marker coordinates under 'reference' in the cluster definition",
                    path=path,
                    body=name,
                )
            frame = int(complete[0])
            reference = track[frame] - track[frame].mean(axis=0)
            _check_not_collinear(reference, path, name, f"frame {frame}: the markers")
        pose, rms = fit_cluster_poses(reference, track, visible)
        good = ~np.isnan(rms)
        meta["reference_frames"][name] = frame
        meta["reconstructed_fraction"][name] = float(good.mean())
        meta["rms_residual_mm"][name] = float(rms[good].mean() * scale_mm) if good.any() else None
        if good.any():
            poses[name] = pose
        else:
            untracked.append(name)
    if not poses:
        raise DataError(
            "no segment has 3 non-collinear visible markers in any frame (segments: "
            f"{', '.join(spec)})",
            path=path,
        )
    used = {m for markers, _ in spec.values() for m in markers}
    meta["unused_markers"] = [label for label in labels if label and label not in used]
    if untracked:
        meta["untracked_bodies"] = untracked
    time = None if rate is None else np.arange(points.shape[0]) / rate
    return Recording.from_arrays(poses, time, source=path, units=unit, meta=meta)


def _read(path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
    """The registry's reader: :func:`read_c3d` with the sidecar or label clusters."""
    return read_c3d(path, units=units)


register_recording_format(
    RecordingFormat(
        "c3d",
        (".c3d",),
        _read,
        "C3D marker file (needs ezc3d): segment poses fitted to marker clusters defined in a "
        "<stem>.clusters.json sidecar or by SEGMENT:MARKER labels",
    )
)
