"""Skin and cluster markers as point measurements: their names and their segments.

The ``c3d-markers`` and ``trc`` formats read every marker as a position-only body of the
recording (:attr:`kinid.Recording.points`), with no rigid fit: a frame in which a segment shows
one or two markers still measures it. A marker is *assigned* to the model segment it sits on by
its point name ``SEGMENT:MARKER``, which comes from, in this order:

1. a *sidecar* JSON file next to the data file (``<stem>.clusters.json`` or
   ``<stem>_clusters.json``, :func:`kinid.recording.formats.c3d_clusters.find_sidecar`), of the
   C3D reader's shape ``{"segments": {"<segment>": ["<marker>", ...]}}``, here with any number of
   markers per segment (``reference`` is accepted and unused). Markers in no segment are left
   out and listed in ``meta["unused_markers"]``;
2. else the labels: a label ``SEGMENT:MARKER`` (split at its last colon) is kept as it is, a
   label without a colon stays a bare point name, which ``--map MARKER=SEGMENT`` assigns (see
   :meth:`kinid.Recording.rename`: several markers mapped onto one segment become
   ``SEGMENT:MARKER``).

Whether the markers determine the motion (at least 3 non-collinear markers per segment over the
recording) is checked when the recording is bound to a model
(:mod:`kinid.identify.markers`), not here.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from kinid.errors import DataError
from kinid.recording.formats.c3d_clusters import find_sidecar, load_definition_file, marker_listing
from kinid.recording.recording import Recording

__all__ = ["MARKER_SEPARATOR", "marker_segments", "marker_recording", "split_marker"]

MARKER_SEPARATOR = ":"
"""Separates a segment from a marker in a point name (``thigh:LKNE``)."""


def split_marker(name: str) -> tuple[str, str] | None:
    """``(segment, marker)`` of a ``SEGMENT:MARKER`` name (split at the last colon), or None."""
    segment, colon, marker = name.rpartition(MARKER_SEPARATOR)
    if colon and segment.strip() and marker.strip():
        return segment.strip(), marker.strip()
    return None


def marker_segments(data: object, where: Path) -> dict[str, str]:
    """Marker label → segment from a ``{"segments": {...}}`` definition; ``where`` names it.

    Raises:
        DataError: Not an object with a non-empty ``segments`` object of label lists, or a
            marker in two segments.
    """
    shape = '{"segments": {"<segment>": ["<marker>", ...]}}'
    segments = data.get("segments") if isinstance(data, Mapping) else None
    unknown = [str(k) for k in data if k not in ("segments", "reference")] if segments else []
    if not isinstance(segments, Mapping) or not segments or unknown:
        extra = f" (unknown keys: {', '.join(unknown)})" if unknown else ""
        raise DataError(f"the marker definition must be a JSON object {shape}{extra}", path=where)
    owner: dict[str, str] = {}
    for segment, markers in segments.items():
        if not isinstance(markers, list) or not all(isinstance(m, str) for m in markers):
            raise DataError(
                "a segment's markers must be a list of marker labels (strings)",
                path=where,
                body=str(segment),
            )
        for label in (m.strip() for m in markers):
            if label in owner:
                raise DataError(
                    f"marker {label!r} is in segments {owner[label]!r} and {segment!r}; a marker "
                    "belongs to one segment",
                    path=where,
                )
            owner[label] = str(segment)
    return owner


def marker_recording(
    labels: list[str],
    points: np.ndarray,
    time: np.ndarray | None,
    unit: str,
    path: Path,
    meta: dict,
) -> Recording:
    """The recording of ``(frames, markers, 3)`` positions as points named by their segments.

    Args:
        labels: The file's marker labels (stripped), one per column of ``points``.
        points: Positions in ``unit``, NaN where missing.
        time: ``(frames,)`` time stamps in seconds, or None.
        unit: The positions' length unit.
        path: The data file (its sidecar, if any, assigns the markers).
        meta: Reader facts to keep; ``marker_source`` and ``unused_markers`` are added.

    Raises:
        DataError: A label held twice, a sidecar marker the file lacks (lists the file's
            markers), an invalid sidecar, or no marker that is ever visible.
    """
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise DataError(
            f"the file holds marker label(s) {', '.join(map(repr, twice))} more than once",
            path=path,
        )
    sidecar = find_sidecar(path)
    names: dict[str, str] = {}
    if sidecar is not None:
        owner = marker_segments(load_definition_file(sidecar), sidecar)
        absent = [m for m in owner if m not in labels]
        if absent:
            raise DataError(
                f"marker(s) {', '.join(map(repr, absent))} of the definition are not in "
                f"{path.name}; its markers: {marker_listing(labels)}",
                path=sidecar,
            )
        names = {label: f"{owner[label]}{MARKER_SEPARATOR}{label}" for label in owner}
        meta["marker_source"] = str(sidecar)
    else:
        names = {label: label for label in labels if label}
        meta["marker_source"] = "labels"
    points = np.where(np.isnan(points).any(axis=2, keepdims=True), np.nan, points)
    out: dict[str, np.ndarray] = {}
    never = []
    for k, label in enumerate(labels):
        if label not in names:
            continue
        if np.isnan(points[:, k, 0]).all():
            never.append(label)
            continue
        out[names[label]] = points[:, k]
    meta["unused_markers"] = [label for label in labels if label and label not in names]
    if never:
        meta["untracked_bodies"] = never
    if not out:
        raise DataError(
            f"no marker is visible in any frame (markers: {marker_listing(labels)})", path=path
        )
    return Recording.from_arrays({}, time, source=path, units=unit, meta=meta, points=out)
