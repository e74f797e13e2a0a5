"""Rigid-body geometry in torch (batched, differentiable) and numpy (float64, for file I/O).

Conventions: quaternions are ``(w, x, y, z)``; a rigid transform is a pair ``(R, t)`` with
``R`` of shape ``(..., 3, 3)`` and ``t`` of shape ``(..., 3)``, meaning ``x ↦ R x + t``.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch
from torch import Tensor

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

_SMALL_ANGLE_SQ = 1e-6


def normalize(v: Tensor, dim: int = -1) -> Tensor:
    """Return ``v`` scaled to unit length along ``dim`` (raw parameters never reach zero norm)."""
    return v / torch.linalg.vector_norm(v, dim=dim, keepdim=True)


def skew(v: Tensor) -> Tensor:
    """Cross-product matrix ``[v]_x`` of shape ``(..., 3, 3)`` for ``v`` of shape ``(..., 3)``."""
    zero = torch.zeros_like(v[..., 0])
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return torch.stack(
        [
            torch.stack([zero, -z, y], dim=-1),
            torch.stack([z, zero, -x], dim=-1),
            torch.stack([-y, x, zero], dim=-1),
        ],
        dim=-2,
    )


def quat_to_matrix(quat: Tensor) -> Tensor:
    """Rotation matrix of a quaternion ``(..., 4)`` (w, x, y, z); it is normalised first."""
    w, x, y, z = normalize(quat).unbind(-1)
    return torch.stack(
        [
            torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        dim=-2,
    )


def so3_exp(rotvec: Tensor) -> Tensor:
    """Rotation matrix ``exp([r]_x)`` of rotation vectors ``(..., 3)``.

    Smooth everywhere, with finite gradients at the identity: near zero the coefficients
    ``sin θ / θ`` and ``(1 - cos θ) / θ²`` use their Taylor series.
    """
    theta_sq = (rotvec * rotvec).sum(-1)
    small = theta_sq < _SMALL_ANGLE_SQ
    safe_sq = torch.where(small, torch.ones_like(theta_sq), theta_sq)
    theta = torch.sqrt(safe_sq)
    a = torch.where(small, 1 - theta_sq / 6 + theta_sq * theta_sq / 120, torch.sin(theta) / theta)
    b = torch.where(
        small, 0.5 - theta_sq / 24 + theta_sq * theta_sq / 720, (1 - torch.cos(theta)) / safe_sq
    )
    k = skew(rotvec)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def so3_log(rot: Tensor) -> Tensor:
    """Rotation vectors ``(..., 3)`` of rotation matrices ``(..., 3, 3)`` (angle in ``[0, π]``).

    Finite everywhere; exact away from ``θ = π``, where the axis is ill-defined (the direction
    then comes from the antisymmetric part and may be inaccurate). Meant for features, not for
    gradients.
    """
    vee = (
        torch.stack(
            [
                rot[..., 2, 1] - rot[..., 1, 2],
                rot[..., 0, 2] - rot[..., 2, 0],
                rot[..., 1, 0] - rot[..., 0, 1],
            ],
            dim=-1,
        )
        / 2.0
    )  # sin θ · axis
    sin = vee.norm(dim=-1, keepdim=True)
    cos = ((rot.diagonal(dim1=-2, dim2=-1).sum(-1, keepdim=True) - 1.0) / 2.0).clamp(-1.0, 1.0)
    angle = torch.atan2(sin, cos)
    scale = torch.where(sin > 1e-8, angle / sin.clamp(min=1e-8), torch.ones_like(sin))
    return vee * scale


def rodrigues(axis: Tensor, angle: Tensor) -> Tensor:
    """Rotations ``(m, 3, 3)`` by ``angle`` ``(m,)`` about a unit ``axis`` ``(3,)``."""
    k = skew(axis)
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device)
    s = torch.sin(angle)[:, None, None]
    c = (1 - torch.cos(angle))[:, None, None]
    return eye + s * k + c * (k @ k)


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
