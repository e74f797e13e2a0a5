"""Rigid-body geometry in torch: batched and differentiable.

Conventions as in :mod:`kinid.geometry` (which also exports these functions): quaternions are
``(w, x, y, z)``; a rigid transform ``(R, t)`` has ``R`` of shape ``(..., 3, 3)`` and ``t`` of
shape ``(..., 3)``, meaning ``x ↦ R x + t``.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["normalize", "skew", "quat_to_matrix", "so3_exp", "so3_log", "rodrigues"]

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
