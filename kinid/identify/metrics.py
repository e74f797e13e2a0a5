"""Pose residuals and the reported error metrics.

Poses are affine ``(..., 3, 4)`` ``[R | t]`` tensors; ``mask`` marks the (frame, body) pairs that
were measured. The training residual is physical: position error in units of ``pos_scale``
(metres) and rotation error in units of ``rot_scale`` (radians), using
``‖R̂ - R‖_F / √2`` (≈ the rotation angle for small errors, smooth at zero).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

__all__ = [
    "DEFAULT_POS_SCALE",
    "DEFAULT_ROT_SCALE",
    "pose_residual",
    "matrix_residual",
    "PoseErrors",
    "pose_errors",
    "reported_errors",
]

DEFAULT_POS_SCALE = 1e-3
"""Position error that weighs as much as :data:`DEFAULT_ROT_SCALE` of rotation: 1 mm."""
DEFAULT_ROT_SCALE = math.radians(0.25)
"""Rotation error that weighs as much as :data:`DEFAULT_POS_SCALE` of position: 0.25 degree."""


def pose_residual(
    pred: Tensor,
    target: Tensor,
    mask: Tensor,
    pos_scale: float = DEFAULT_POS_SCALE,
    rot_scale: float = DEFAULT_ROT_SCALE,
) -> Tensor:
    """Scaled physical residual, ``(..., 12)``: 3 position then 9 rotation-matrix entries.

    Its squared norm per pair is ``|Δp|² / pos_scale² + ‖ΔR‖²_F / (2 rot_scale²)``; unmeasured
    pairs are zero.
    """
    pos = (pred[..., 3] - target[..., 3]) / pos_scale
    rot = (pred[..., :3] - target[..., :3]).flatten(-2) / (math.sqrt(2.0) * rot_scale)
    return torch.cat([pos, rot], dim=-1) * mask.unsqueeze(-1).to(pred.dtype)


def matrix_residual(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Unscaled residual of the 12 non-constant entries of the 4×4 matrices, ``(..., 12)``.

    Its mean square over 16 entries is the reference paper's reconstruction MSE.
    """
    return (pred - target).flatten(-2) * mask.unsqueeze(-1).to(pred.dtype)


def _angles(pred: Tensor, target: Tensor) -> Tensor:
    """Rotation angle between ``pred`` and ``target`` rotations, radians, stable near 0 and π."""
    delta = pred[..., :3].transpose(-1, -2) @ target[..., :3]
    cos = (delta.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) / 2.0
    skew = torch.stack(
        [
            delta[..., 2, 1] - delta[..., 1, 2],
            delta[..., 0, 2] - delta[..., 2, 0],
            delta[..., 1, 0] - delta[..., 0, 1],
        ],
        dim=-1,
    )
    sin = skew.norm(dim=-1) / 2.0
    return torch.atan2(sin, cos)


class PoseErrors(dict):
    """Error metrics of a set of predictions (a ``dict`` of floats, JSON-ready).

    Keys: ``mse`` (the paper's metric: mean over all 16 entries of the 4×4 matrices of every
    measured (frame, body) pair, metres), ``pos_rmse_mm``, ``rot_rmse_deg``, ``frames`` and
    ``pairs`` (how many were measured).
    """


def pose_errors(
    pred: Tensor, target: Tensor, mask: Tensor, points: Sequence[int] = ()
) -> PoseErrors:
    """Reported errors of predicted poses ``(m, n, 3, 4)`` against measured ones.

    Args:
        pred: Predicted affine poses.
        target: Measured affine poses (any values where ``mask`` is False).
        mask: ``(m, n)`` True where measured.
        points: Columns of the bodies measured by position only: left out of the rotation
            error (``rot_rmse_deg`` is NaN when every measured pair is such a body's).

    Returns:
        The metrics over all measured pairs (NaN where there are none).
    """
    mask = mask.bool()
    pairs = int(mask.sum())
    if pairs == 0:
        nan = float("nan")
        return PoseErrors(mse=nan, pos_rmse_mm=nan, rot_rmse_deg=nan, frames=0, pairs=0)
    pred_m, target_m = pred[mask], target[mask]
    squared = (pred_m - target_m).square().sum()
    mse = float(squared) / (16.0 * pairs)
    pos = (pred_m[..., 3] - target_m[..., 3]).square().sum(-1)
    turning = mask.clone()
    turning[:, list(points)] = False
    angles = _angles(pred[turning], target[turning])
    rot = math.degrees(float(angles.square().mean().sqrt())) if angles.numel() else math.nan
    return PoseErrors(
        mse=mse,
        pos_rmse_mm=1e3 * float(pos.mean().sqrt()),
        rot_rmse_deg=rot,
        frames=int(mask.any(dim=1).sum()),
        pairs=pairs,
    )


def reported_errors(
    pred: Tensor, target: Tensor, mask: Tensor, anchor: int | None, points: Sequence[int] = ()
) -> PoseErrors:
    """The errors a run reports.

    ``mse`` is over every measured pair (the paper's metric); position and rotation RMSE are over
    the predicted bodies only: the ``anchor`` column, which the chain reproduces exactly, is left
    out of those, and the position-only bodies (``points``) out of the rotation error.
    """
    predicted = mask.clone()
    if anchor is not None:
        predicted[:, anchor] = False
    out = pose_errors(pred, target, predicted, points)
    out["mse"] = pose_errors(pred, target, mask)["mse"]
    return out
