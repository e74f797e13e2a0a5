"""What the functional start places: the measured frames of tracked bodies and marker segments.

A pose-tracked body's measured frame is its tracker. A segment measured by markers as points
(:mod:`kinid.identify.markers`) has one too once at least 3 non-collinear markers are seen
together: the frame of its markers' layout (:func:`kinid.identify.markers.marker_layout`),
whose pose in every frame with 3 visible markers is the layout's rigid fit (Kabsch). Its place
on the segment is the rigid fit of the layout onto the markers' points on the segment (their
tracker offsets), and placing it places every marker (layout coordinates → segment frame).

The functional start (:mod:`kinid.identify.start.functional_start`) fits hinges to the relative
poses of these frames; the refinement then fits the raw marker points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from kinid.identify.markers import MIN_MARKERS, marker_layout
from kinid.model.kinematic_model import TRACKER
from kinid.recording.formats.c3d_clusters import fit_cluster_poses

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun
    from kinid.model.kinematic_model import KinematicModel

__all__ = ["Tracked", "tracked_units", "unit_parents"]

BLOCKED = -2
"""A unit's parent index when the nearest tracked body above it is measured by position only."""


@dataclass
class Tracked:
    """One measured frame: a pose-tracked body's tracker, or a marker segment's layout frame.

    Attributes:
        name: The model body it is on (the start's pair keys, ``pairs[name]``).
        trackers: Its tracker frames: the body's tracker, or the segment's marker frames.
        markers: Whether it is a marker segment (its trackers are points).
    """

    name: str
    trackers: list[str]
    markers: bool = False
    _poses: np.ndarray | None = field(default=None, repr=False)
    _layout: np.ndarray | None = field(default=None, repr=False)

    def measure(self, run: IdentifyRun) -> None:
        """Fit the layout and its poses of a marker segment (once; a tracker needs nothing)."""
        if self.markers and self._poses is None:
            track = np.stack([run.recording.points[n] for n in self.trackers], axis=1)
            self._layout, self._poses = marker_layout(track)

    def poses(self, run: IdentifyRun) -> np.ndarray:
        """``(frames, 4, 4)`` world poses of the measured frame, NaN where not measured."""
        if not self.markers:
            return run.recording.poses[self.name]
        self.measure(run)
        return self._poses

    def placeable(self, run: IdentifyRun) -> bool:
        """Whether a marker segment's frame is measured at all (3 markers seen together)."""
        return not self.markers or bool(np.isfinite(self.poses(run)[:, 0, 0]).any())

    def offset(self, run: IdentifyRun) -> np.ndarray:
        """``(4, 4)`` the measured frame in the body.

        For a marker segment, the rigid fit of its layout onto its markers' points on the
        segment; the identity at their centroid while they are collinear (not placed yet).
        """
        model = run.model
        if not self.markers:
            return _transform(model, self.trackers[0]).matrix()
        self.measure(run)
        known = np.isfinite(self._layout).all(axis=1)
        places = np.stack([_transform(model, t).matrix()[:3, 3] for t in self.trackers])
        fit = fit_cluster_poses(self._layout[known], places[known][None])[0][0]
        if not np.isfinite(fit).all():
            fit = np.eye(4)
            fit[:3, 3] = places[known].mean(axis=0)
        return fit

    def set_offset(self, run: IdentifyRun, matrix: np.ndarray) -> None:
        """Put the measured frame at ``matrix`` in the body (a marker segment: every marker)."""
        model = run.model
        if not self.markers:
            _transform(model, self.trackers[0]).set_matrix(matrix)
            return
        self.measure(run)
        for tracker, point in zip(self.trackers, self._layout, strict=True):
            if np.isfinite(point).all():
                place = np.eye(4)
                place[:3, 3] = matrix[:3, :3] @ point + matrix[:3, 3]
                _transform(model, tracker).set_matrix(place)

    def fit_markers(self, run: IdentifyRun, frames: np.ndarray, body: np.ndarray) -> None:
        """Put each marker of a marker segment at its mean place on the segment over ``frames``.

        One noisy frame's rigid fit would carry its error to every marker (a rotation error at
        the anchor's markers is tens of millimetres at the next joint); each marker's mean in
        the segment frame, over every frame it is seen in, averages it out.

        Args:
            run: The run.
            frames: ``(f,)`` recording frames.
            body: ``(f, 4, 4)`` the segment's world poses the start model gives in them.
        """
        track = np.stack([run.recording.points[n][frames] for n in self.trackers], axis=1)
        inverse = np.linalg.inv(body)
        local = np.einsum("fij,fnj->fni", inverse[:, :3, :3], track) + inverse[:, None, :3, 3]
        seen = np.isfinite(local).all(axis=2)  # (f, n)
        for k, tracker in enumerate(self.trackers):
            if seen[:, k].any():
                place = np.eye(4)
                place[:3, 3] = local[seen[:, k], k].mean(axis=0)
                _transform(run.model, tracker).set_matrix(place)


def _transform(model: KinematicModel, frame: str):
    return model.frame_transforms[model.frame_names.index(frame)]


def tracked_units(run: IdentifyRun) -> list[Tracked]:
    """The chain's pose-tracked bodies, then its segments with at least 3 marker points.

    A segment with markers that is itself pose-tracked, or with fewer markers, is no unit (its
    markers keep their places).
    """
    chain, model = run.chain, run.model
    units = [
        Tracked(body, [tracker])
        for body, tracker in zip(chain.bodies, chain.trackers, strict=True)
        if body not in chain.points
    ]
    pose_bodies = {unit.name for unit in units}
    segments: dict[str, list[str]] = {}
    for body in chain.points:
        if model.frame_kind(body) == TRACKER and model.parent(body) not in pose_bodies:
            segments.setdefault(model.parent(body), []).append(body)
    units.extend(
        Tracked(segment, names, markers=True)
        for segment, names in segments.items()
        if len(names) >= MIN_MARKERS
    )
    return units


def unit_parents(run: IdentifyRun, units: list[Tracked]) -> list[int]:
    """For each unit, the index of the nearest unit above it; -1 at the top.

    :data:`BLOCKED` where a body measured by position only comes first (no relative pose to
    fit a hinge to), as :meth:`kinid.identify.chain.TrackedChain.tracked_parents` sees it.
    """
    model, points = run.model, set(run.chain.points)
    index = {unit.name: i for i, unit in enumerate(units)}
    out = []
    for unit in units:
        frame = model.parent(unit.name)
        while frame is not None and frame not in index and frame not in points:
            frame = model.parent(frame)
        out.append(-1 if frame is None else index.get(frame, BLOCKED))
    return out
