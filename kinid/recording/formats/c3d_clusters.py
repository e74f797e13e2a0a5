"""Marker clusters of C3D files: their definition, its sidecar file, and the rigid fit.

A segment is a rigid cluster of at least three markers. Its definition (which markers, and
optionally their coordinates in the segment frame) is a ``{"segments": ..., "reference": ...}``
dict or JSON file (see :mod:`kinid.recording.formats.c3d`), found by
:func:`find_sidecar` next to a C3D file, or else taken from ``SEGMENT:MARKER`` labels by
:func:`clusters_from_labels`. :func:`fit_cluster_poses` fits a segment's pose in every frame
(Kabsch/Umeyama without scaling).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from kinid.errors import DataError

__all__ = [
    "COLLINEAR_TOLERANCE",
    "SUBSET_CONDITION",
    "SIDECAR_SUFFIXES",
    "ClusterSpec",
    "fit_cluster_poses",
    "parse_definition",
    "check_not_collinear",
    "load_definition_file",
    "find_sidecar",
    "marker_listing",
    "clusters_from_labels",
]

COLLINEAR_TOLERANCE = 1e-2
"""Visible markers whose RMS spread across their best-fit line is below this fraction of their
RMS spread along it are collinear: the rotation about that line is undetermined."""

SUBSET_CONDITION = 10.0
"""A frame's visible markers are used when the rotation they fix is at most this many times
less certain, about its weakest axis, than the rotation all the cluster's markers fix: three
markers nearly on a line (one of four hidden) fix the rotation about that line by their small
spread across it alone, so 0.5 mm of noise there can turn the fit by tens of degrees. Random
layouts of four markers in a box have their worst three at 1.8-5.4 times; the 1-DOF knee of
``benchmarks/bench_markers.py`` (seed 3) had one at 64 times, whose fits were off by up to
175°."""

SIDECAR_SUFFIXES = (".clusters.json", "_clusters.json")
"""Endings that, appended to a C3D file's stem, name its cluster-definition sidecar."""

_DEFINITION_KEYS = ("segments", "reference")
_MAX_LISTED = 60
ClusterSpec = dict[str, tuple[list[str], np.ndarray | None]]
"""Segment → (marker labels, ``(n, 3)`` reference coordinates or None)."""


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
        markers are visible, they are collinear in the reference, or they fix the rotation
        more than :data:`SUBSET_CONDITION` times less well than all the markers seen in any
        frame do) and ``(m,)`` RMS residuals over the visible markers (NaN where the pose is).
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
    # the rotation's information about its weakest axis is the sum of the two smaller spreads
    ok &= SUBSET_CONDITION**2 * (spread[:, 0] + spread[:, 1]) >= _weakest(reference, visible)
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


def _weakest(reference: np.ndarray, visible: np.ndarray) -> float:
    """The rotational information about the weakest axis of the markers seen in any frame.

    For centred coordinates ``q_k`` the rotation's information is ``Σ (|q|² I - q qᵀ)``, whose
    smallest eigenvalue is the sum of the two smaller eigenvalues of ``Σ q qᵀ``.
    """
    seen = visible.any(axis=0)
    if int(seen.sum()) < 3:
        return 0.0
    centred = reference[seen] - reference[seen].mean(axis=0)
    spread = np.linalg.eigvalsh(centred.T @ centred)
    return float(spread[0] + spread[1])


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def parse_definition(data: object, where: Path) -> ClusterSpec:
    """Validate a ``{"segments": ..., "reference": ...}`` definition; ``where`` names it.

    Raises:
        DataError: Unknown keys, a segment with fewer than three distinct markers, a marker in
            two segments, a reference that does not give exactly the segment's markers as
            ``[x, y, z]``, or collinear reference markers.
    """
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
        check_not_collinear(reference, where, name, "the reference markers")
        spec[name] = (labels, reference)
    return spec


def check_not_collinear(reference: np.ndarray, where: Path, segment: str, what: str) -> None:
    """Refuse ``(n, 3)`` marker coordinates that are collinear or coincide.

    Raises:
        DataError: Naming ``where``, the segment and ``what`` the coordinates are.
    """
    centred = reference - reference.mean(axis=0)
    spread = np.linalg.eigvalsh(centred.T @ centred)
    if not (spread[2] > 0 and spread[1] > COLLINEAR_TOLERANCE**2 * spread[2]):
        raise DataError(
            f"{what} are collinear (or coincide); a rigid-body pose needs at least 3 "
            "non-collinear markers",
            path=where,
            body=segment,
        )


def load_definition_file(path: Path) -> object:
    """The JSON content of a cluster-definition file (not yet validated).

    Raises:
        DataError: The file is missing, a directory, unreadable, not UTF-8 or not JSON.
    """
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


def find_sidecar(path: Path) -> Path | None:
    """The cluster-definition sidecar of a C3D file (:data:`SIDECAR_SUFFIXES`), or None.

    Raises:
        DataError: Both sidecars exist.
    """
    found = [path.with_name(path.stem + s) for s in SIDECAR_SUFFIXES]
    found = [p for p in found if p.is_file()]
    if len(found) > 1:
        raise DataError(
            f"two cluster-definition sidecars: {found[0].name} and {found[1].name}; keep one",
            path=path,
        )
    return found[0] if found else None


def marker_listing(labels: list[str]) -> str:
    """Marker labels for a message: quoted, comma-separated, the first 60 of them."""
    shown = ", ".join(repr(label) for label in labels[:_MAX_LISTED]) or "(none)"
    more = len(labels) - _MAX_LISTED
    return shown + (f", ... ({more} more)" if more > 0 else "")


def clusters_from_labels(labels: list[str], path: Path) -> ClusterSpec:
    """Segments from ``SEGMENT:MARKER`` labels (split at the last colon), without references.

    Raises:
        DataError: No label has a colon, or a segment has fewer than three markers.
    """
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
            + marker_listing(labels),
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
