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
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kinid.errors import DataError
from kinid.recording.units import UNIT_SCALES, check_unit

__all__ = [
    "Recording",
    "Sampling",
    "ORTHONORMAL_TOLERANCE",
    "SAMPLING_TOLERANCE",
]

ORTHONORMAL_TOLERANCE = 1e-3
"""Largest ``|RᵀR - I|`` entry accepted for a measured rotation (float32 exports reach ~1e-6)."""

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

    @classmethod
    def from_arrays(
        cls,
        poses: Mapping[str, np.ndarray],
        time: np.ndarray | Sequence[float] | None = None,
        *,
        source: str | Path | None = None,
        units: str = "m",
        meta: dict | None = None,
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

        Raises:
            DataError: No bodies, an unknown unit, a wrong shape, frame counts that differ,
                infinite values, a bad bottom row, a non-orthonormal rotation, a body that is
                never tracked, a time vector of the wrong length or with non-finite values, a
                time stamp earlier than the previous one, or a repeated time stamp with
                different poses (these name the first such frame, counted from 0 in the input).
        """
        where = {"path": source}
        check_unit(units, source)
        if not poses:
            raise DataError("no tracked bodies in the recording", **where)
        scale = UNIT_SCALES[units]
        out: dict[str, np.ndarray] = {}
        frames = None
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
            _check_poses(array, name, where)
            array[:, :3, 3] *= scale
            out[str(name)] = array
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
            repeats = _repeated_frames(stamps, out, where)
            if repeats.size:
                keep = np.ones(stamps.shape[0], dtype=bool)
                keep[repeats] = False
                stamps = stamps[keep]
                out = {name: pose[keep] for name, pose in out.items()}
                kept["dropped_duplicate_frames"] = int(repeats.size)
        return cls(
            poses=out,
            time=stamps,
            source=None if source is None else str(source),
            units=units,
            meta=kept,
        )

    @property
    def bodies(self) -> list[str]:
        """Tracked body names, in the order of the file."""
        return list(self.poses)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return next(iter(self.poses.values())).shape[0]

    def tracked(self) -> dict[str, np.ndarray]:
        """Body name → ``(m,)`` bool, True where the body was tracked."""
        return {name: ~np.isnan(pose[:, 0, 0]) for name, pose in self.poses.items()}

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
        """A copy with bodies renamed by ``mapping`` (data name → model name).

        Raises:
            DataError: A mapped name that is not in the recording (lists its bodies), or two
                bodies mapped onto one name.
        """
        for name in mapping:
            if name not in self.poses:
                raise DataError(
                    f"--map names body {name!r}, which is not in the data; data bodies: "
                    + ", ".join(self.poses),
                    path=self.source,
                )
        renamed: dict[str, np.ndarray] = {}
        for name, pose in self.poses.items():
            target = mapping.get(name, name)
            if target in renamed:
                raise DataError(
                    f"two data bodies are mapped onto {target!r}", path=self.source, body=name
                )
            renamed[target] = pose
        return Recording(renamed, self.time, self.source, self.units, dict(self.meta))

    def select(self, frames: np.ndarray) -> Recording:
        """A copy holding only the given frames (an index array or a boolean mask)."""
        return Recording(
            {name: pose[frames] for name, pose in self.poses.items()},
            None if self.time is None else self.time[frames],
            self.source,
            self.units,
            dict(self.meta),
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
        return (
            f"{self.n_frames} frames, {len(self.poses)} bodies ({', '.join(self.poses)}), "
            f"{rate_text}, {dropped_text}{100 * self.missing_fraction():.1f} % missing"
        )


def _check_poses(array: np.ndarray, name: str, where: dict) -> None:
    """Refuse infinite values, bad bottom rows and non-rigid rotations; NaN out missing frames.

    ``array`` is modified: a frame with any NaN becomes all NaN, and the bottom row of the
    others exactly ``0 0 0 1``.
    """
    if np.isinf(array).any():
        frame = int(np.flatnonzero(np.isinf(array).any(axis=(1, 2)))[0])
        raise DataError(f"frame {frame}: the pose contains infinite values", body=name, **where)
    missing = np.isnan(array).any(axis=(1, 2))
    array[missing] = np.nan
    if missing.all():
        raise DataError("the body is never tracked (every frame is NaN)", body=name, **where)
    good = array[~missing]
    bottom = np.abs(good[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    if (bottom > 1e-6).any():
        frame = int(np.flatnonzero(~missing)[np.argmax(bottom)])
        raise DataError(
            f"frame {frame}: the bottom row of a pose must be 0 0 0 1; got "
            f"{good[np.argmax(bottom), 3].tolist()}",
            body=name,
            **where,
        )
    array[~missing, 3] = (0.0, 0.0, 0.0, 1.0)  # exact, rounding (up to 1e-6) dropped
    rotations = good[:, :3, :3]
    with np.errstate(all="ignore"):  # huge entries overflow to inf, which fails the test
        gram = np.einsum("mji,mjk->mik", rotations, rotations) - np.eye(3)
        error = np.abs(gram).max(axis=(1, 2))
        det = np.linalg.det(rotations)
    bad = ~(error <= ORTHONORMAL_TOLERANCE) | ~(det > 0)
    if bad.any():
        index = int(np.argmax(bad))
        frame = int(np.flatnonzero(~missing)[index])
        raise DataError(
            f"frame {frame}: the rotation is not orthonormal with determinant +1 "
            f"(|RᵀR - I| = {error[index]:.3g}, det = {det[index]:.4g}); poses must be "
            "rigid transforms",
            body=name,
            **where,
        )


def _repeated_frames(
    stamps: np.ndarray, poses: Mapping[str, np.ndarray], where: dict
) -> np.ndarray:
    """Indices of the frames that repeat the previous frame exactly (time stamp and poses).

    Raises:
        DataError: At the first frame whose time stamp is earlier than the previous one, or
            equal to it with a different pose of some body.
    """
    steps = np.diff(stamps)
    backwards = np.flatnonzero(steps < 0) + 1
    same = np.flatnonzero(steps == 0) + 1
    differs = np.zeros(same.shape, dtype=bool)
    culprit = np.full(same.shape, "", dtype=object)
    for name, pose in poses.items():
        a, b = pose[same], pose[same - 1]
        unequal = ~((a == b) | (np.isnan(a) & np.isnan(b))).all(axis=(1, 2))
        culprit[unequal & ~differs] = name
        differs |= unequal
    clashes = same[differs]
    first_back = int(backwards[0]) if backwards.size else None
    first_clash = int(clashes[0]) if clashes.size else None
    if first_back is not None and (first_clash is None or first_back < first_clash):
        k = first_back
        now, before = float(stamps[k]), float(stamps[k - 1])
        raise DataError(
            f"frame {k}: time {now!r} s is earlier than {before!r} s at frame {k - 1}; time "
            "stamps must increase (frames out of order?)",
            **where,
        )
    if first_clash is not None:
        k = first_clash
        raise DataError(
            f"frame {k}: time {float(stamps[k])!r} s repeats frame {k - 1}'s time stamp with a "
            "different pose; time stamps must increase (only exact duplicate frames are "
            "dropped)",
            body=str(culprit[np.flatnonzero(differs)[0]]),
            **where,
        )
    return same
