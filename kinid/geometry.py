"""Rigid-body geometry in numpy (float64, for file I/O) and torch (batched, differentiable).

Conventions: quaternions are ``(w, x, y, z)``; a rigid transform is a pair ``(R, t)`` with
``R`` of shape ``(..., 3, 3)`` and ``t`` of shape ``(..., 3)``, meaning ``x ↦ R x + t``.

The numpy functions are defined here and import no torch (the model readers use them); the torch
ones live in :mod:`kinid.tensor_geometry` and are exported here too, imported on first use.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from kinid.tensor_geometry import normalize as normalize
    from kinid.tensor_geometry import quat_to_matrix as quat_to_matrix
    from kinid.tensor_geometry import rodrigues as rodrigues
    from kinid.tensor_geometry import skew as skew
    from kinid.tensor_geometry import so3_exp as so3_exp
    from kinid.tensor_geometry import so3_log as so3_log

__all__ = [
    "np_nearest_rotation",
    "homogeneous",
    "translation",
    "pose_matrix",
    "matrix_pos_quat",
    "np_rotvec_to_matrix",
    "normalize",
    "so3_log",
    "skew",
    "quat_to_matrix",
    "so3_exp",
    "rodrigues",
    "np_quat_to_matrix",
    "np_matrix_to_quat",
    "np_quat_mul",
    "np_axis_angle_quat",
]

_TENSOR_FUNCTIONS = ("normalize", "skew", "quat_to_matrix", "so3_exp", "so3_log", "rodrigues")


def __getattr__(name: str) -> Any:
    """The torch functions of :mod:`kinid.tensor_geometry`, imported on first use (PEP 562)."""
    if name not in _TENSOR_FUNCTIONS:
        raise AttributeError(f"module 'kinid.geometry' has no attribute {name!r}")
    value = getattr(importlib.import_module("kinid.tensor_geometry"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names with the torch functions not imported yet."""
    return sorted(set(globals()) | set(__all__))


# --- numpy float64 helpers for readers and writers -------------------------------------------


def np_quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of ``(..., 4)`` (w, x, y, z) quaternions, float64.

    Each quaternion is normalised first; a NaN quaternion gives a NaN matrix.
    """
    quat = np.asarray(quat, dtype=np.float64)
    w, x, y, z = np.moveaxis(quat / np.linalg.norm(quat, axis=-1, keepdims=True), -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def np_matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with ``w >= 0`` of a rotation matrix (Shepperd's method)."""
    m = np.asarray(rot, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > max(m[0, 0], m[1, 1], m[2, 2]):
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    quat = np.array(q)
    quat /= np.linalg.norm(quat)
    return quat if quat[0] >= 0 else -quat


def np_quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def np_axis_angle_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` radians about ``axis`` (normalised first)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def np_rotvec_to_matrix(rotvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(m, 3, 3)`` of ``(m, 3)`` rotation vectors (vectorised Rodrigues)."""
    angle = np.linalg.norm(rotvecs, axis=1)
    axis = rotvecs / np.where(angle > 0, angle, 1.0)[:, None]
    k = np.zeros((len(rotvecs), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k -= k.transpose(0, 2, 1)
    sin, cos = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + sin * k + (1.0 - cos) * (k @ k)


def np_nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The rotation closest to a ``(3, 3)`` matrix in the Frobenius norm (SVD, det +1).

    The mean of rotation matrices projected back onto SO(3) is their chordal mean.
    """
    u, _, vt = np.linalg.svd(matrix)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def homogeneous(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(4, 4) float64 matrix of a rotation and a translation."""
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = trans
    return out


def translation(vec: Iterable[float]) -> np.ndarray:
    """(4, 4) pure translation."""
    return homogeneous(np.eye(3), np.asarray(list(vec), dtype=np.float64))


def pose_matrix(pos: Iterable[float], quat: np.ndarray) -> np.ndarray:
    """(4, 4) float64 matrix of a position and a ``(w, x, y, z)`` quaternion."""
    return homogeneous(np_quat_to_matrix(np.asarray(quat, dtype=np.float64)), np.asarray(pos))


def matrix_pos_quat(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pos (3,), quat (4,))`` of a rigid (4, 4) matrix, the inverse of :func:`pose_matrix`."""
    return np.array(matrix[:3, 3], dtype=np.float64), np_matrix_to_quat(matrix[:3, :3])
