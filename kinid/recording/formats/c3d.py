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
   ``walk_clusters.json`` (both existing is an error;
   :data:`~kinid.recording.formats.c3d_clusters.SIDECAR_SUFFIXES`). This is the only way to
   give a definition through :func:`kinid.read_recording` and the CLI;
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
  below :data:`~kinid.recording.formats.c3d_clusters.COLLINEAR_TOLERANCE` times their spread
  along it), the segment is missing (NaN) in that frame. A best fit that would be a reflection
  is corrected to the best proper rotation.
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
parameter record are checked (:func:`kinid.recording.formats.c3d_header.check_c3d_layout`); a
file that fails is refused as damaged, naming the record and its byte offset. The cluster
definitions and the rigid fit are in :mod:`kinid.recording.formats.c3d_clusters`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from kinid.errors import DataError
from kinid.recording.formats.c3d_clusters import (
    check_not_collinear,
    clusters_from_labels,
    find_sidecar,
    fit_cluster_poses,
    load_definition_file,
    marker_listing,
    parse_definition,
)
from kinid.recording.formats.c3d_header import check_c3d_layout
from kinid.recording.formats.c3d_markers import marker_recording
from kinid.recording.recording import Recording
from kinid.recording.units import UNIT_SCALES, resolve_unit

__all__ = ["read_c3d", "read_c3d_markers"]


def _value(parameters: Mapping[str, Any], name: str) -> Any:
    entry = parameters.get(name)
    return None if entry is None else entry.get("value")


def _load_c3d(path: Path) -> tuple[list[str], np.ndarray, float | None, str | None]:
    """Labels, ``(frames, markers, 3)`` positions (NaN where missing), rate, POINT:UNITS."""
    try:
        import ezc3d
    except ImportError as exc:
        raise DataError(
            "reading C3D files needs the ezc3d package, which is not installed: pip install ezc3d",
            path=path,
        ) from exc
    first, last = check_c3d_layout(path)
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
    return resolve_unit(units, found or None, "POINT:UNITS", path)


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
        sidecar = find_sidecar(path)
        if sidecar is None:
            spec, source = clusters_from_labels(labels, path), "labels"
        else:
            spec = parse_definition(load_definition_file(sidecar), sidecar)
            source = str(sidecar)
    elif isinstance(clusters, Mapping):
        spec, source = parse_definition(clusters, path), "argument"
    else:
        definition = Path(clusters)
        spec = parse_definition(load_definition_file(definition), definition)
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
                f"markers: {marker_listing(labels)}",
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
            check_not_collinear(reference, path, name, f"frame {frame}: the markers")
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


def read_c3d_markers(path: str | Path, units: str | None = None) -> Recording:
    """Read a C3D file's markers as point measurements (format ``c3d-markers``), no rigid fit.

    Each marker is a position-only body named ``SEGMENT:MARKER``
    (:mod:`kinid.recording.formats.c3d_markers` says where the segment comes from); gaps are as
    for :func:`read_c3d`. ``meta`` holds ``frame_rate``, ``marker_count``, ``marker_source`` and
    ``unused_markers``.

    Raises:
        DataError: ezc3d is not installed, the file is missing, not C3D, damaged or truncated, its
            unit is unknown, a label is held twice, or the sidecar is invalid or names a marker
            the file lacks.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError("no such file" if not path.exists() else "is not a file", path=path)
    labels, points, rate, found_unit = _load_c3d(path)
    unit = _file_units(found_unit, units, path)
    meta = {"format": "c3d-markers", "frame_rate": rate, "marker_count": len(labels)}
    time = None if rate is None else np.arange(points.shape[0]) / rate
    return marker_recording(labels, points, time, unit, path, meta)
