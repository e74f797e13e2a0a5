"""Checks of a recording's raw arrays: rigid poses, points, joint readings, time order.

:meth:`kinid.recording.recording.Recording.from_arrays` runs them; each raises
:class:`kinid.DataError` naming the body (or joint reading) and the frame at fault.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from kinid.errors import DataError

__all__ = [
    "ORTHONORMAL_TOLERANCE",
    "check_poses",
    "joint_readings",
    "measured_points",
    "repeated_frames",
]

ORTHONORMAL_TOLERANCE = 1e-3
"""Largest ``|RᵀR - I|`` entry accepted for a measured rotation (float32 exports reach ~1e-6)."""


def check_poses(array: np.ndarray, name: str, where: dict) -> None:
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


def measured_points(
    points: Mapping[str, np.ndarray], poses: Mapping[str, np.ndarray], scale: float, where: dict
) -> dict[str, np.ndarray]:
    """Position-only bodies as float64 ``(m, 3)`` arrays in metres (see :meth:`from_arrays`)."""
    out: dict[str, np.ndarray] = {}
    for name, raw in points.items():
        name = str(name)
        if name in poses:
            raise DataError(
                "is given both as a pose and as a point; a body is measured one way",
                body=name,
                **where,
            )
        try:
            array = np.array(raw, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise DataError(f"points are not numeric ({exc})", body=name, **where) from exc
        if array.ndim != 2 or array.shape[1] != 3:
            raise DataError(
                f"a point-tracked body's positions must have shape (frames, 3); got {array.shape}",
                body=name,
                **where,
            )
        if np.isinf(array).any():
            frame = int(np.flatnonzero(np.isinf(array).any(axis=1))[0])
            raise DataError(f"frame {frame}: the point is infinite", body=name, **where)
        missing = np.isnan(array).any(axis=1)
        if missing.all():
            raise DataError("the point is never measured (every frame is NaN)", body=name, **where)
        array[missing] = np.nan
        out[name] = array * scale
    return out


def joint_readings(joints: Mapping[str, np.ndarray], where: dict) -> dict[str, np.ndarray]:
    """Joint readings as float64 ``(m,)`` arrays (see :meth:`from_arrays`)."""
    out: dict[str, np.ndarray] = {}
    for name, raw in joints.items():
        name = str(name)
        try:
            array = np.array(raw, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise DataError(f"readings are not numeric ({exc})", joint=name, **where) from exc
        if array.ndim != 1:
            raise DataError(
                f"joint readings must have shape (frames,); got {array.shape}", joint=name, **where
            )
        if np.isinf(array).any():
            frame = int(np.flatnonzero(np.isinf(array))[0])
            raise DataError(f"frame {frame}: the reading is infinite", joint=name, **where)
        if np.isnan(array).all():
            raise DataError("the joint is never read (every frame is NaN)", joint=name, **where)
        out[name] = array
    return out


def repeated_frames(stamps: np.ndarray, poses: Mapping[str, np.ndarray], where: dict) -> np.ndarray:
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
        axes = tuple(range(1, pose.ndim))
        unequal = ~((a == b) | (np.isnan(a) & np.isnan(b))).all(axis=axes)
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
