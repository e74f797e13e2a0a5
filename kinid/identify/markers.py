"""Skin and cluster markers bound to the model: one learned point per marker on its segment.

A recording's point body named ``SEGMENT:MARKER`` (:mod:`kinid.recording.formats.c3d_markers`)
is a marker on the model segment ``SEGMENT``. :func:`bind_markers` gives each such marker a
tracker frame ``SEGMENT__MARKER`` on its segment, whose learnable offset is the marker's place on
the segment, and renames the point to that frame; the chain then measures it by position only
(:class:`kinid.identify.chain.TrackedChain` ``points``). Several markers on one segment are
several such points, so a frame with one or two visible markers of a segment still counts.

Without joint readings and without a pose-tracked body, the markers must determine the motion:
every segment with markers needs at least 3 non-collinear markers over the recording (their
layout on the segment, :func:`marker_layout`). The tracked root segment (one with no moving
joint above it, :func:`kinid.identify.chain.find_anchor`) moves in the world, so its pose in each
frame is the rigid fit of its markers' layout where at least 3 are visible: it anchors the chain
(frames with fewer are not used), and its markers are not points of the chain. The refinement
corrects that pose frame by frame with the angles, its markers then point residuals of their
layout (:mod:`kinid.identify.refinement.root_pose`). A recording whose root segment carries no
markers is a registered chain (its root is taken to be still).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kinid.errors import DataError, UnknownNameError
from kinid.identify.chain import find_anchor
from kinid.model.kinematic_model import TRACKER, KinematicModel
from kinid.recording.formats.c3d_clusters import COLLINEAR_TOLERANCE, fit_cluster_poses
from kinid.recording.formats.c3d_markers import split_marker
from kinid.recording.recording import Recording

__all__ = ["MARKER_ANCHOR", "MIN_MARKERS", "bind_markers", "marker_layout", "marker_frame"]

MARKER_ANCHOR = "marker_anchor"
"""Key of a bound recording's ``meta`` that describes its marker-anchored root segment."""

MIN_MARKERS = 3
"""Non-collinear markers a segment needs over the recording when markers alone are measured."""
_ROUNDS = 5


def marker_frame(segment: str, marker: str) -> str:
    """The tracker frame of a marker on a segment."""
    return f"{segment}__{marker}"


def marker_layout(track: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The markers' coordinates on their segment and the segment's pose in every frame.

    A generalised Procrustes fit: the layout starts as the frame showing the most markers
    (centred), and alternates the rigid fit of every frame (:func:`fit_cluster_poses`, where
    at least 3 non-collinear markers are visible) with each marker's mean position in the fitted
    frames.

    Args:
        track: ``(m, n, 3)`` measured marker positions, NaN where missing.

    Returns:
        ``(n, 3)`` layout (NaN for a marker never seen with 2 others) and ``(m, 4, 4)`` poses
        (NaN where not fitted).
    """
    visible = np.isfinite(track).all(axis=2)
    first = int(np.argmax(visible.sum(axis=1)))
    layout = np.where(visible[first, :, None], track[first], np.nan)
    layout -= np.nanmean(layout, axis=0)
    poses = np.full((track.shape[0], 4, 4), np.nan)
    for _ in range(_ROUNDS):
        known = np.isfinite(layout).all(axis=1)
        if known.sum() < MIN_MARKERS:
            break
        poses, _ = fit_cluster_poses(np.nan_to_num(layout), track, visible & known)
        good = np.isfinite(poses[:, 0, 0])
        if not good.any():
            break
        rot, trans = poses[good, :3, :3], poses[good, :3, 3]
        local = np.einsum("fji,fnj->fni", rot, track[good] - trans[:, None])  # (g, n, 3)
        seen = visible[good]
        counts = seen.sum(axis=0)
        total = np.where(seen[..., None], local, 0.0).sum(axis=0)
        layout = np.where(counts[:, None] > 0, total / np.maximum(counts, 1)[:, None], np.nan)
    return layout, poses


def _collinear(layout: np.ndarray) -> bool:
    known = layout[np.isfinite(layout).all(axis=1)]
    if len(known) < MIN_MARKERS:
        return True
    spread = np.linalg.eigvalsh((known - known.mean(0)).T @ (known - known.mean(0)))
    return not (spread[2] > 0 and spread[1] > COLLINEAR_TOLERANCE**2 * spread[2])


def _segments(model: KinematicModel, recording: Recording) -> dict[str, list[str]]:
    """Segment → its point bodies (``SEGMENT:MARKER`` names, or a point named as the segment)."""
    bodies = [n for n in model.frame_names if model.frame_kind(n) != TRACKER]
    out: dict[str, list[str]] = {}
    for name in recording.points:
        if name in model.frame_names:
            segment = name if model.frame_kind(name) != TRACKER else model.parent(name)
            out.setdefault(segment, []).append(name)
            continue
        split = split_marker(name)
        if split is None:
            continue  # the chain names it, with the model's bodies
        try:
            segment = model.resolve_frame(split[0])
        except UnknownNameError:
            segment = None
        if segment is None or model.frame_kind(segment) == TRACKER:
            where = recording.source or "the recording"
            raise UnknownNameError(
                "segment",
                split[0],
                bodies,
                context=f"{where}: marker {name!r} is on a segment the model "
                f"{model.source or model.name} lacks",
            )
        out.setdefault(segment, []).append(name)
    return out


def bind_markers(model: KinematicModel, recording: Recording) -> Recording:
    """Give every marker its tracker frame on its segment (see the module docstring).

    Returns:
        The recording with markers renamed to their frames (``meta["markers"]``: marker →
        frame), and, when markers alone are measured, the root segment's fitted poses
        (``meta["marker_anchor"]``: its segment, markers, fitted frames, the markers'
        ``layout`` in the fitted frame and their ``track``, ``(m, k, 3)`` world positions,
        metres).

    Raises:
        UnknownNameError: A marker on a segment the model lacks (lists the model's bodies).
        DataError: Markers alone (no pose-tracked body, no joint reading) and a segment with
            fewer than 3 markers, or with collinear ones, over the recording (names it).
    """
    segments = _segments(model, recording)
    if not segments:
        return recording
    points = dict(recording.points)
    poses = dict(recording.poses)
    meta = dict(recording.meta)
    if not poses and not recording.joints:
        layouts = {}
        for segment, names in segments.items():
            track = np.stack([points[n] for n in names], axis=1)
            layouts[segment] = marker_layout(track)
            if len(names) < MIN_MARKERS or _collinear(layouts[segment][0]):
                raise DataError(
                    "every body is measured by position only ("
                    + ", ".join(recording.points)
                    + f") and there are no joint readings; segment {segment!r} has "
                    + (
                        f"{len(names)} marker(s) ({', '.join(names)})"
                        if len(names) < MIN_MARKERS
                        else "no 3 non-collinear markers visible together"
                    )
                    + ": markers alone determine the motion only with at least 3 non-collinear "
                    "markers per segment over the recording; add markers, the robot's joint "
                    "readings (joint:<coordinate>) or a pose-tracked body",
                    path=recording.source,
                )
        root = find_anchor(model, list(segments))
        if root is not None:
            segment = list(segments)[root]
            fitted = layouts[segment][1]
            poses[segment] = fitted
            names = segments.pop(segment)
            layout = layouts[segment][0]
            track = np.stack([points.pop(name) for name in names], axis=1)
            track[:, ~np.isfinite(layout).all(axis=1)] = np.nan  # no place in the layout
            meta[MARKER_ANCHOR] = {
                "segment": segment,
                "markers": list(names),
                "frames": int(np.isfinite(fitted[:, 0, 0]).sum()),
                "layout": np.nan_to_num(layout).tolist(),
                "track": track,
            }
    renamed: dict[str, str] = {}
    for segment, names in segments.items():
        for name in names:
            split = split_marker(name)
            if name in model.frame_names or split is None:
                continue  # a point body that is a model frame already
            frame = marker_frame(segment, split[1])
            if frame not in model.frame_names:
                model.add_tracker(segment, name=frame)
            renamed[name] = frame
    points = {renamed.get(n, n): p for n, p in points.items()}
    meta["markers"] = renamed
    return replace(recording, poses=poses, points=points, meta=meta)
