"""A motion recording: the measured world poses of tracked bodies over time.

:class:`Recording` is what every data reader returns and what an identification run consumes.
Poses are float64 ``(m, 4, 4)`` homogeneous transforms in metres, one array per tracked body; a
frame where a body was not tracked is a row of NaN. :meth:`Recording.from_arrays` validates the
arrays (shape, finiteness, rotation orthonormality, time order) and raises :class:`kinid.DataError`
naming the file, the body and the frame at fault.

Time stamps must increase. A frame that repeats the previous one exactly (same time stamp, same
poses, as some exporters write when a frame is sent twice) is dropped and counted in
``meta["dropped_duplicate_frames"]``; a repeated time stamp with different poses, or a time
stamp earlier than the one before it, is an error. Sampling need not be uniform (jitter, gaps):
:meth:`Recording.rate` is the median step's rate and :meth:`Recording.sampling` describes how
irregular the steps are.

Two more kinds of measurement may come with the poses (robot calibration):

- **points**: a body measured by position only (a laser tracker's reflector, one marker), an
  ``(m, 3)`` array in the same world and length unit as the poses, NaN where missing. The point
  sits at an unknown place on the body, which the run identifies.
- **joint readings**: the robot's own reading of a joint coordinate (an encoder), an ``(m,)``
  array per q column (named as the model's coordinates, :attr:`kinid.KinematicModel.joint_names`),
  in the model's units (radians for angles, metres for slides; ``units`` does not scale them),
  NaN where missing. The run treats a reading as the coordinate up to a learnable offset.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from kinid.errors import DataError
from kinid.recording.streams import JointStream
from kinid.recording.units import UNIT_SCALES, check_unit
from kinid.recording.validation import (
    ORTHONORMAL_TOLERANCE,
    check_poses,
    joint_readings,
    measured_points,
    repeated_frames,
)

__all__ = [
    "Recording",
    "Sampling",
    "ORTHONORMAL_TOLERANCE",
    "SAMPLING_TOLERANCE",
]

SAMPLING_TOLERANCE = 0.1
"""A time step off the median step by more than this share of it counts as irregular."""


@dataclass(frozen=True)
class Sampling:
    """How regularly a recording's frames are spaced in time.

    Attributes:
        median_step: The median time step (seconds) between consecutive frames.
        min_step: The smallest step.
        max_step: The largest step (a gap in the recording shows here).
        irregular_fraction: Share of steps that differ from the median by more than
            :data:`SAMPLING_TOLERANCE` of it.
    """

    median_step: float
    min_step: float
    max_step: float
    irregular_fraction: float

    @property
    def uniform(self) -> bool:
        """True when every step is within :data:`SAMPLING_TOLERANCE` of the median."""
        return self.irregular_fraction == 0.0

    @property
    def step_ratio(self) -> float:
        """The largest step over the smallest."""
        return self.max_step / self.min_step


@dataclass
class Recording:
    """Measured poses of tracked bodies.

    Attributes:
        poses: Body name → ``(m, 4, 4)`` float64 world pose in metres; NaN rows where missing.
        time: ``(m,)`` time stamps in seconds, or None when the data has none.
        source: The file the recording was read from, if any.
        units: The length unit of the file before conversion to metres.
        meta: Reader-specific facts (frame rate, format version, ...), JSON-serialisable;
            ``dropped_duplicate_frames`` when :meth:`from_arrays` dropped repeated frames.
    """

    poses: dict[str, np.ndarray]
    time: np.ndarray | None = None
    source: str | None = None
    units: str = "m"
    meta: dict = field(default_factory=dict)
    points: dict[str, np.ndarray] = field(default_factory=dict)
    """Body name → ``(m, 3)`` float64 measured position in metres (position-only bodies)."""
    joints: dict[str, np.ndarray] = field(default_factory=dict)
    """Coordinate name → ``(m,)`` float64 joint reading (radians or metres), NaN where missing."""
    joint_streams: dict[str, JointStream] = field(default_factory=dict)
    """Coordinate name → its readings as streamed, at their own stamps (a ROS bag's; empty for
    readings given at the frames): :mod:`kinid.recording.streams`."""

    @classmethod
    def from_arrays(
        cls,
        poses: Mapping[str, np.ndarray],
        time: np.ndarray | Sequence[float] | None = None,
        *,
        source: str | Path | None = None,
        units: str = "m",
        meta: dict | None = None,
        points: Mapping[str, np.ndarray] | None = None,
        joints: Mapping[str, np.ndarray] | None = None,
        joint_streams: Mapping[str, JointStream] | None = None,
    ) -> Recording:
        """Validate raw pose arrays and build a recording in metres.

        Args:
            poses: Body name → ``(m, 4, 4)`` poses in ``units``. A frame with any NaN in a body's
                pose means that body was not tracked in that frame.
            time: Optional ``(m,)`` time stamps (seconds), increasing. A frame that repeats the
                previous frame's time stamp and poses exactly is dropped; ``meta`` then holds
                ``dropped_duplicate_frames``, their number.
            source: File name used in error messages.
            units: ``m``, ``cm`` or ``mm``; positions are converted to metres.
            meta: Reader-specific facts to keep.
            points: Body name → ``(m, 3)`` positions in ``units`` of position-only bodies (NaN
                rows where missing); a body is either here or in ``poses``.
            joints: Coordinate name → ``(m,)`` joint readings (radians or metres, not scaled
                by ``units``), NaN where missing.
            joint_streams: Coordinate name → the readings as streamed (kept as given; the
                names must be readings of ``joints``).

        Raises:
            DataError: No bodies, an unknown unit, a wrong shape, frame counts that differ,
                infinite values, a bad bottom row, a non-orthonormal rotation, a body that is
                never tracked, a time vector of the wrong length or with non-finite values, a
                time stamp earlier than the previous one, or a repeated time stamp with
                different poses (these name the first such frame, counted from 0 in the input).
        """
        where = {"path": source}
        check_unit(units, source)
        if not poses and not points:
            raise DataError("no tracked bodies in the recording", **where)
        scale = UNIT_SCALES[units]
        out: dict[str, np.ndarray] = {}
        frames = None
        extra_points = measured_points(points or {}, poses, scale, where)
        extra_joints = joint_readings(joints or {}, where)
        if not poses:
            frames = next(iter(extra_points.values())).shape[0]
        for name, raw in poses.items():
            try:
                array = np.array(raw, dtype=np.float64)
            except (TypeError, ValueError, OverflowError) as exc:
                raise DataError(f"poses are not numeric ({exc})", body=name, **where) from exc
            if array.ndim != 3 or array.shape[1:] != (4, 4):
                raise DataError(
                    f"poses must have shape (frames, 4, 4); got {array.shape}", body=name, **where
                )
            if frames is None:
                frames = array.shape[0]
            elif array.shape[0] != frames:
                raise DataError(
                    f"has {array.shape[0]} frames but other bodies have {frames}",
                    body=name,
                    **where,
                )
            check_poses(array, name, where)
            array[:, :3, 3] *= scale
            out[str(name)] = array
        for label, array in [
            *(("body", (n, a)) for n, a in extra_points.items()),
            *(("joint", (n, a)) for n, a in extra_joints.items()),
        ]:
            if array[1].shape[0] != frames:
                raise DataError(
                    f"has {array[1].shape[0]} frames but other measurements have {frames}",
                    **{label: array[0]},
                    **where,
                )
        stamps = None
        kept = dict(meta or {})
        if time is not None:
            try:
                stamps = np.asarray(time, dtype=np.float64)
            except (TypeError, ValueError, OverflowError) as exc:
                raise DataError(f"time is not numeric ({exc})", **where) from exc
            stamps = stamps.reshape(-1)
            if stamps.shape[0] != frames:
                raise DataError(
                    f"time has {stamps.shape[0]} entries but the poses have {frames} frames",
                    **where,
                )
            if not np.isfinite(stamps).all():
                raise DataError("time contains NaN or infinite values", **where)
            every = {**out, **extra_points, **{f"joint {k}": v for k, v in extra_joints.items()}}
            repeats = repeated_frames(stamps, every, where)
            if repeats.size:
                keep = np.ones(stamps.shape[0], dtype=bool)
                keep[repeats] = False
                stamps = stamps[keep]
                out = {name: pose[keep] for name, pose in out.items()}
                extra_points = {name: p[keep] for name, p in extra_points.items()}
                extra_joints = {name: r[keep] for name, r in extra_joints.items()}
                kept["dropped_duplicate_frames"] = int(repeats.size)
        return cls(
            poses=out,
            time=stamps,
            source=None if source is None else str(source),
            units=units,
            meta=kept,
            points=extra_points,
            joints=extra_joints,
            joint_streams={k: v for k, v in (joint_streams or {}).items() if k in extra_joints},
        )

    @property
    def bodies(self) -> list[str]:
        """Tracked body names: pose-tracked ones in the order of the file, then point ones."""
        return [*self.poses, *self.points]

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        for arrays in (self.poses, self.points, self.joints):
            if arrays:
                return next(iter(arrays.values())).shape[0]
        return 0

    def tracked(self) -> dict[str, np.ndarray]:
        """Body name → ``(m,)`` bool, True where the body was tracked."""
        out = {name: ~np.isnan(pose[:, 0, 0]) for name, pose in self.poses.items()}
        out.update({name: ~np.isnan(p[:, 0]) for name, p in self.points.items()})
        return out

    def positions(self, name: str) -> np.ndarray:
        """``(m, 3)`` measured positions of a body (pose- or point-tracked), NaN where missing."""
        if name in self.points:
            return self.points[name]
        return self.poses[name][:, :3, 3]

    def missing_fraction(self) -> float:
        """Share of (frame, body) entries that are missing."""
        flags = np.stack(list(self.tracked().values()))
        return float(1.0 - flags.mean())

    def sampling(self) -> Sampling | None:
        """How regular the time steps are, or None without time (or with fewer than 2 frames).

        Only positive steps count (a recording built from :meth:`from_arrays` has no other).
        """
        if self.time is None or len(self.time) < 2:
            return None
        steps = np.diff(self.time)
        steps = steps[steps > 0]
        if steps.size == 0:
            return None
        median = float(np.median(steps))
        irregular = np.abs(steps - median) > SAMPLING_TOLERANCE * median
        return Sampling(median, float(steps.min()), float(steps.max()), float(irregular.mean()))

    def rate(self) -> float | None:
        """Frame rate in Hz from the median time step (robust to jitter and gaps), or None."""
        sampling = self.sampling()
        return None if sampling is None else 1.0 / sampling.median_step

    def rename(self, mapping: Mapping[str, str]) -> Recording:
        """A copy with bodies (and joint readings) renamed by ``mapping`` (data → model name).

        Several point bodies mapped onto one name ``SEGMENT`` are markers on that segment: each
        becomes ``SEGMENT:MARKER`` (:mod:`kinid.recording.formats.c3d_markers`).

        Raises:
            DataError: A mapped name that is neither a body nor a joint reading of the
                recording (lists both), or two bodies (two readings) mapped onto one name.
        """
        for name in mapping:
            if name not in self.poses and name not in self.points and name not in self.joints:
                readings = f"; joint readings: {', '.join(self.joints)}" if self.joints else ""
                raise DataError(
                    f"--map names body {name!r}, which is not in the data; data bodies: "
                    + ", ".join(self.bodies)
                    + readings,
                    path=self.source,
                )
        renamed: dict[str, np.ndarray] = {}
        renamed_points: dict[str, np.ndarray] = {}
        onto = Counter(mapping[n] for n in self.points if n in mapping)
        for name in self.bodies:
            target = mapping.get(name, name)
            if name in self.points and name in mapping and onto[target] > 1:
                target = f"{target}:{name}"  # one of several markers on the segment
            if target in renamed or target in renamed_points:
                raise DataError(
                    f"two data bodies are mapped onto {target!r}", path=self.source, body=name
                )
            if name in self.poses:
                renamed[target] = self.poses[name]
            else:
                renamed_points[target] = self.points[name]
        joints: dict[str, np.ndarray] = {}
        for name, values in self.joints.items():
            target = mapping.get(name, name)
            if target in joints:
                raise DataError(
                    f"two joint readings are mapped onto {target!r}", path=self.source, joint=name
                )
            joints[target] = values
        streams = {mapping.get(n, n): stream for n, stream in self.joint_streams.items()}
        return replace(
            self,
            poses=renamed,
            points=renamed_points,
            joints=joints,
            meta=dict(self.meta),
            joint_streams=streams,
        )

    def select(self, frames: np.ndarray) -> Recording:
        """A copy holding only the given frames (an index array or a boolean mask)."""
        return Recording(
            {name: pose[frames] for name, pose in self.poses.items()},
            None if self.time is None else self.time[frames],
            self.source,
            self.units,
            dict(self.meta),
            {name: p[frames] for name, p in self.points.items()},
            {name: r[frames] for name, r in self.joints.items()},
            dict(self.joint_streams),
        )

    def summary(self) -> str:
        """One line: frames, bodies, rate (and how irregular it is), dropped frames, missing share.

        Non-uniform sampling is flagged with the share of irregular steps (see
        :data:`SAMPLING_TOLERANCE`) and the largest over the smallest step.
        """
        rate = self.rate()
        rate_text = "rate unknown" if rate is None else f"{rate:.4g} Hz"
        sampling = self.sampling()
        if sampling is not None and not sampling.uniform:
            rate_text += (
                f" (non-uniform sampling: {100 * sampling.irregular_fraction:.1f} % of steps off "
                f"the median by > {100 * SAMPLING_TOLERANCE:.0f} %, max/min step "
                f"{sampling.step_ratio:.3g})"
            )
        dropped = int(self.meta.get("dropped_duplicate_frames", 0))
        dropped_text = f"{dropped} duplicate frames dropped, " if dropped else ""
        names = [*self.poses, *(f"{name} (point)" for name in self.points)]
        readings = ""
        if self.joints:
            readings = f", {len(self.joints)} joint readings ({', '.join(self.joints)})"
        return (
            f"{self.n_frames} frames, {len(names)} bodies ({', '.join(names)}){readings}, "
            f"{rate_text}, {dropped_text}{100 * self.missing_fraction():.1f} % missing"
        )
