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
"""

from __future__ import annotations

import numpy as np

from kinid.errors import DataError

__all__ = ["relative_poses", "hinge_axis", "pivot_point", "rotation_between"]


def relative_poses(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """``A(t)⁻¹ · B(t)`` of ``(m, 4, 4)`` poses (rows with NaN stay NaN)."""
    return np.linalg.inv(parent) @ child


def _rotvecs(rot: np.ndarray) -> np.ndarray:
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
    vectors = _rotvecs(relative[:, :3, :3] @ reference.T)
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
