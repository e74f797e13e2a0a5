"""Frames the refinement left out as outliers, restarted from their neighbours' angles.

A (frame, body) pair whose residual is far above the typical one gets weight 0 in the
refinement (:func:`kinid.identify.residual_weights.robust_weights`). That is right for a wrong
pose (a swapped marker), but a pose can also be far off because the frame's *angles* started in
the wrong place: the encoder's angles for a frame with a body missing are poor, the frame's
Gauss-Newton steps then end in a wrong local minimum of its own, or the pair is rejected at once,
and a pair of weight 0 no longer pulls its angles anywhere. Such a frame stays out of the fit, and
the estimate loses its information. Motion is smooth, so the angles of the nearest frames that
fit are a good start for it: each rejected frame is solved again by inverse kinematics (geometry
fixed) from the angles of its nearest fitting frame before and after it, and takes the result
when that fits its poses better.
"""

from __future__ import annotations

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.ik import solve_ik
from kinid.identify.metrics import pose_residual

__all__ = ["RESCUE_IK_ITERATIONS", "rescue_frames"]

RESCUE_IK_ITERATIONS = 30
"""Most inverse-kinematics iterations per restart of a rejected frame."""


def rescue_frames(
    chain,
    batch: Batch,
    q: Tensor,
    residual: Tensor,
    weights: Tensor,
    pos_scale: float,
    rot_scale: float,
) -> tuple[Tensor, int]:
    """Restart the angles of the frames with a rejected pair from their fitting neighbours.

    Args:
        chain: The :class:`kinid.identify.chain.TrackedChain`, at the current geometry.
        batch: The refinement's frames, in time order.
        q: ``(m, n_dof)`` current coordinates.
        residual: ``(m, n, 6)`` current scaled residual
            (:func:`kinid.identify.metrics.pose_residual`).
        weights: ``(m, n)`` robust weights; a measured pair of weight 0 is rejected.
        pos_scale: Position residual scale (metres).
        rot_scale: Rotation residual scale (radians).

    Returns:
        The coordinates with the rescued frames' replaced, and how many frames were rescued
        (their poses now fit better, counting a pair's squared residual at most up to the
        largest one the weights accept).
    """
    rejected = ((weights <= 0.0) & batch.mask).any(dim=1)
    norms = residual.norm(dim=-1)
    # a frame whose only measured pose is the anchor's fits whatever its angles: no start
    seen = (batch.mask & (norms > 1e-6)).any(dim=1)
    fitting = torch.nonzero(seen & ~rejected).flatten()
    lost = torch.nonzero(rejected).flatten()
    if len(lost) == 0 or len(fitting) == 0:
        return q, 0
    kept = (weights > 0.0) & batch.mask
    ceiling = float(norms[kept].max()) if bool(kept.any()) else float(norms.max())

    def truncated_cost(r: Tensor, rows: Tensor) -> Tensor:
        per_pair = r.norm(dim=-1).clamp(max=ceiling).square()
        return (per_pair * batch.mask[rows]).sum(dim=1)

    part = batch[lost]
    best_q, best_cost = q[lost], truncated_cost(residual[lost], lost)
    after = torch.searchsorted(fitting, lost).clamp(max=len(fitting) - 1)
    before = (after - 1).clamp(min=0)
    for neighbour in (fitting[before], fitting[after]):
        start = q[neighbour]
        candidate = solve_ik(chain, part, start, RESCUE_IK_ITERATIONS, pos_scale, rot_scale)
        with torch.no_grad():
            pred = chain(candidate, part.anchor, part.readings)
        r = pose_residual(pred, part.world, part.mask, pos_scale, rot_scale)
        cost = truncated_cost(r, lost)
        better = cost < best_cost
        best_q = torch.where(better[:, None], candidate, best_q)
        best_cost = torch.where(better, cost, best_cost)
    changed = (best_q != q[lost]).any(dim=1)
    out = q.clone()
    out[lost] = best_q
    return out, int(changed.sum())
