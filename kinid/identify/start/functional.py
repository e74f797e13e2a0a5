"""Functional joint estimates from the relative motion of two tracked segments.

Given the measured poses of a parent segment A and a child segment B over time:

- :func:`hinge_axis`: the axis of a hinge between them, as the principal direction of the
  rotation vectors of ``R_AB(t) · R_AB(ref)ᵀ`` (for a hinge all of them are parallel to the axis
  in A's frame).
- :func:`pivot_point`: the point fixed in both frames in the least-squares sense (the SCoRE
  idea): ``c_A ≈ R_AB(t) c_B + t_AB(t)`` for all t, solved linearly for ``(c_A, c_B)``. For a hinge
  every point of the axis fits; the minimum-norm solution is returned.

They need no model and take well under a second; the identification run uses them to place a
start model's first joint on the data (``--init functional``).

The classical functional methods, as reference estimators (from the world poses of both segments,
implemented from their published definitions):

- :func:`score_centre`: SCoRE (Ehrig et al. 2006, J. Biomech. 39:2798), the centre of rotation
  ``(c_A, c_B)`` fixed in both segment frames, minimising
  ``Σ_t ‖R_A(t) c_A + t_A(t) − R_B(t) c_B − t_B(t)‖²`` (one linear least-squares problem).
- :func:`sara_axis`: SARA (Ehrig et al. 2007, J. Biomech. 40:2150), the axis of rotation: the same
  stacked system ``[R_A, −R_B] (c_A, c_B) = t_B − t_A`` is rank-deficient for a hinge, every point
  of the axis solving it; the right singular vector of the smallest singular value is the axis
  direction in both frames, the truncated (rank-5) solution a point on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinid.errors import DataError

__all__ = [
    "rotation_vectors",
    "relative_poses",
    "hinge_axis",
    "pivot_point",
    "rotation_between",
    "score_centre",
    "sara_axis",
    "FunctionalCentre",
    "FunctionalAxis",
    "MIN_FRAMES",
    "MIN_SPREAD_DEG",
]

MIN_FRAMES = 10
"""Fewest frames with both segments measured that :func:`score_centre` / :func:`sara_axis` take."""
MIN_SPREAD_DEG = 1.5
"""Smallest RMS spread of the relative rotation (degrees) about each direction a method needs
(a uniform sweep over about 5° has a spread of 1.44°)."""


def relative_poses(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """``A(t)⁻¹ · B(t)`` of ``(m, 4, 4)`` poses (rows with NaN stay NaN)."""
    return np.linalg.inv(parent) @ child


def rotation_vectors(rot: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis × angle, radians) of ``(m, 3, 3)`` rotation matrices."""
    vee = 0.5 * np.stack(
        [rot[:, 2, 1] - rot[:, 1, 2], rot[:, 0, 2] - rot[:, 2, 0], rot[:, 1, 0] - rot[:, 0, 1]], 1
    )
    sin = np.linalg.norm(vee, axis=1, keepdims=True)
    cos = np.clip((np.trace(rot, axis1=1, axis2=2)[:, None] - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arctan2(sin, cos)
    return vee * np.where(sin > 1e-12, angle / np.maximum(sin, 1e-12), 1.0)


def hinge_axis(relative: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Hinge axis in A's and in B's frame from relative poses ``(m, 4, 4)``.

    Returns:
        ``(axis_in_A, axis_in_B, planarity)``; planarity is the share of the rotation that lies
        along the axis (1 for a perfect hinge).

    Raises:
        DataError: Fewer than 10 frames or less than 5° of relative rotation.
    """
    relative = relative[np.isfinite(relative).all(axis=(1, 2))]
    if len(relative) < 10:
        raise DataError("a functional axis needs at least 10 frames with both bodies measured")
    reference = relative[len(relative) // 2, :3, :3]
    vectors = rotation_vectors(relative[:, :3, :3] @ reference.T)
    _, singular, vt = np.linalg.svd(vectors, full_matrices=False)
    if singular[0] / np.sqrt(len(vectors)) < np.radians(5.0) / 3:
        raise DataError("less than about 5° of relative rotation: no functional axis")
    axis_a = vt[0] / np.linalg.norm(vt[0])
    axis_b = reference.T @ axis_a
    planarity = float(singular[0] ** 2 / np.sum(singular**2))
    return axis_a, axis_b, planarity


def pivot_point(relative: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Point fixed in both frames: ``(c_A, c_B, rms_mm)`` from relative poses ``(m, 4, 4)``.

    ``rms_mm`` is how far ``R_AB c_B + t_AB`` strays from ``c_A`` (RMS, millimetres).
    """
    relative = relative[np.isfinite(relative).all(axis=(1, 2))]
    m = len(relative)
    lhs = np.zeros((3 * m, 6))
    lhs[:, :3] = np.tile(np.eye(3), (m, 1))
    lhs[:, 3:] = -relative[:, :3, :3].reshape(3 * m, 3)
    rhs = relative[:, :3, 3].reshape(3 * m)
    solution, *_ = np.linalg.lstsq(lhs, rhs, rcond=1e-9)
    residual = lhs @ solution - rhs
    return (
        solution[:3],
        solution[3:],
        1e3 * float(np.sqrt(np.mean(residual.reshape(m, 3) ** 2) * 3)),
    )


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        other = np.eye(3)[np.argmin(np.abs(a))]
        axis = np.cross(a, other)
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / sin
    return np.eye(3) + sin * k + (1 - cos) * k @ k


@dataclass(frozen=True)
class FunctionalCentre:
    """A centre of rotation fixed in two segments (:func:`score_centre`).

    Attributes:
        centre_in_parent: ``(3,)`` the centre in the parent segment's frame (metres).
        centre_in_child: ``(3,)`` the same point in the child segment's frame.
        rms_mm: RMS distance between the two images of the centre over the frames (mm).
        frames: Frames used (both segments measured).
    """

    centre_in_parent: np.ndarray
    centre_in_child: np.ndarray
    rms_mm: float
    frames: int


@dataclass(frozen=True)
class FunctionalAxis:
    """An axis of rotation fixed in two segments (:func:`sara_axis`).

    Attributes:
        axis_in_parent: ``(3,)`` unit axis direction in the parent segment's frame.
        axis_in_child: ``(3,)`` the same direction in the child's frame (same sense).
        point_in_parent: ``(3,)`` a point of the axis in the parent's frame (metres): the one
            whose child-frame image is closest to the child frame's origin.
        point_in_child: ``(3,)`` that point in the child's frame.
        rms_mm: RMS distance between the two images of that point over the frames (mm).
        hinge_ratio: Smallest over second-smallest singular value of the stacked system: near 0
            for a hinge, near 1 when the motion is not about one axis.
        frames: Frames used (both segments measured).
    """

    axis_in_parent: np.ndarray
    axis_in_child: np.ndarray
    point_in_parent: np.ndarray
    point_in_child: np.ndarray
    rms_mm: float
    hinge_ratio: float
    frames: int


def _stacked_system(
    parent_poses: np.ndarray, child_poses: np.ndarray, method: str
) -> tuple[np.ndarray, np.ndarray, int]:
    """``[R_A, −R_B]`` ``(3m, 6)`` and ``t_B − t_A`` ``(3m,)`` over the frames measuring both.

    Raises:
        DataError: Not ``(m, 4, 4)`` arrays of one length, or fewer than :data:`MIN_FRAMES`
            frames with both segments measured.
    """
    parent_poses = np.asarray(parent_poses, dtype=np.float64)
    child_poses = np.asarray(child_poses, dtype=np.float64)
    for label, poses in (("parent", parent_poses), ("child", child_poses)):
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise DataError(f"{method}: {label} poses must be (frames, 4, 4), got {poses.shape}")
    if len(parent_poses) != len(child_poses):
        raise DataError(f"{method}: {len(parent_poses)} parent but {len(child_poses)} child frames")
    both = np.isfinite(parent_poses).all(axis=(1, 2)) & np.isfinite(child_poses).all(axis=(1, 2))
    m = int(both.sum())
    if m < MIN_FRAMES:
        raise DataError(
            f"{method} needs at least {MIN_FRAMES} frames with both segments measured, got {m}"
        )
    parent, child = parent_poses[both], child_poses[both]
    lhs = np.concatenate([parent[:, :3, :3], -child[:, :3, :3]], axis=2).reshape(3 * m, 6)
    rhs = (child[:, :3, 3] - parent[:, :3, 3]).reshape(3 * m)
    return lhs, rhs, m


def _spread_deg(singular: float, frames: int) -> float:
    """RMS relative rotation (degrees) about the direction of a singular value of the system.

    For small motions ``σ² ≈ m · var(angle) / 2`` (the singular vector has half its norm in
    each segment), so the spread is ``σ √2 / √m``.
    """
    return math.degrees(singular * math.sqrt(2.0 / frames))


def _rms_mm(lhs: np.ndarray, solution: np.ndarray, rhs: np.ndarray, frames: int) -> float:
    residual = lhs @ solution - rhs
    return 1e3 * math.sqrt(float(residual @ residual) / frames)


def _moving_system(parent_poses, child_poses, method: str, what: str):
    """The stacked system, its SVD ``(U, σ, Vᵀ)``, right-hand side and frame count.

    Raises:
        DataError: Less than :data:`MIN_SPREAD_DEG` of relative rotation (no ``what``).
    """
    lhs, rhs, m = _stacked_system(parent_poses, child_poses, method)
    u, singular, vt = np.linalg.svd(lhs, full_matrices=False)
    if _spread_deg(singular[4], m) < MIN_SPREAD_DEG:
        raise DataError(
            f"{method}: less than about 5° of relative rotation (spread "
            f"{_spread_deg(singular[4], m):.2g}° < {MIN_SPREAD_DEG}°): no {what} of rotation"
        )
    return lhs, (u, singular, vt), rhs, m


def score_centre(parent_poses: np.ndarray, child_poses: np.ndarray) -> FunctionalCentre:
    """SCoRE: the centre of rotation fixed in both segments, by linear least squares.

    Solves ``R_A(t) c_A + t_A(t) = R_B(t) c_B + t_B(t)`` for all frames t in the least-squares
    sense. Frames where either segment is missing (NaN) are skipped.

    Args:
        parent_poses: ``(m, 4, 4)`` world poses of the parent segment (metres).
        child_poses: ``(m, 4, 4)`` world poses of the child segment, same frames.

    Returns:
        The centre in both frames and its RMS residual.

    Raises:
        DataError: Bad shapes, fewer than :data:`MIN_FRAMES` frames with both segments, or a
            relative rotation that does not spread at least :data:`MIN_SPREAD_DEG` about two
            independent directions (for motion about one axis, such as a hinge, the centre can
            slide along the axis: use :func:`sara_axis`).
    """
    lhs, (u, singular, vt), rhs, m = _moving_system(parent_poses, child_poses, "SCoRE", "centre")
    if _spread_deg(singular[5], m) < MIN_SPREAD_DEG:
        raise DataError(
            "SCoRE: the relative rotation is (nearly) about a single axis (spread "
            f"{_spread_deg(singular[5], m):.2g}° about the second direction < {MIN_SPREAD_DEG}°): "
            "the centre is undetermined along it; use sara_axis for a hinge"
        )
    solution = vt.T @ ((u.T @ rhs) / singular)
    return FunctionalCentre(
        centre_in_parent=solution[:3],
        centre_in_child=solution[3:],
        rms_mm=_rms_mm(lhs, solution, rhs, m),
        frames=m,
    )


def sara_axis(parent_poses: np.ndarray, child_poses: np.ndarray) -> FunctionalAxis:
    """SARA: the axis of rotation fixed in both segments.

    The stacked system ``[R_A(t), −R_B(t)] (c_A, c_B) = t_B(t) − t_A(t)`` of :func:`score_centre`
    is solved by every point of a hinge's axis. Its right singular vector of the smallest
    singular value gives the axis direction in both frames, the solution truncated to the other
    five singular values a point on the axis, which is then moved along the axis to the point
    closest to the child frame's origin. Frames where either segment is missing are skipped.

    Args:
        parent_poses: ``(m, 4, 4)`` world poses of the parent segment (metres).
        child_poses: ``(m, 4, 4)`` world poses of the child segment, same frames.

    Returns:
        The axis (direction and point) in both frames, its RMS residual and how hinge-like the
        motion is.

    Raises:
        DataError: Bad shapes, fewer than :data:`MIN_FRAMES` frames with both segments, or a
            relative rotation with less than :data:`MIN_SPREAD_DEG` of spread.
    """
    lhs, (u, singular, vt), rhs, m = _moving_system(parent_poses, child_poses, "SARA", "axis")
    solution = vt[:5].T @ ((u[:, :5].T @ rhs) / singular[:5])
    direction = vt[5]
    in_parent, in_child = direction[:3], direction[3:]
    slide = -float(solution[3:] @ in_child) / float(in_child @ in_child)
    solution = solution + slide * direction
    return FunctionalAxis(
        axis_in_parent=in_parent / np.linalg.norm(in_parent),
        axis_in_child=in_child / np.linalg.norm(in_child),
        point_in_parent=solution[:3],
        point_in_child=solution[3:],
        rms_mm=_rms_mm(lhs, solution, rhs, m),
        hinge_ratio=float(singular[5] / singular[4]),
        frames=m,
    )
