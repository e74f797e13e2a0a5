"""Frames the refinement left out as outliers, restarted from their neighbours' angles.

A (frame, body) pair whose residual is far above the typical one gets weight 0 in the
refinement (:func:`kinid.identify.refinement.residual_weights.robust_weights`). That is right for a
wrong
pose (a swapped marker), but a pose can also be far off because the frame's *angles* started in
the wrong place: the encoder's angles for a frame with a body missing are poor, the frame's
Gauss-Newton steps then end in a wrong local minimum of its own, or the pair is rejected at once,
and a pair of weight 0 no longer pulls its angles anywhere. Such a frame stays out of the fit, and
the estimate loses its information. Motion is smooth, so the angles of the nearest frames that
fit are a good start for it: each rejected frame is solved again by inverse kinematics (geometry
fixed) from the angles of its nearest fitting frame before and after it, and takes the result
when fewer of its poses are then off the accepted ones.
"""

from __future__ import annotations

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.metrics import pose_residual
from kinid.identify.refinement.forward_ad import chain_arguments
from kinid.identify.refinement.ik import solve_ik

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
        The coordinates with the rescued frames' replaced, and how many frames were rescued:
        fewer poses of such a frame are now off the largest residual the weights accept, and
        it fits better than before (a pair's squared residual counted at most up to that one).
    """
    rejected = ((weights <= 0.0) & batch.mask).any(dim=1)
    norms = residual.norm(dim=-1)
    fitting = torch.nonzero(_moves(chain, batch.mask).any(dim=1) & ~rejected).flatten()
    lost = torch.nonzero(rejected).flatten()
    kept = (weights > 0.0) & batch.mask
    if len(lost) == 0 or len(fitting) == 0 or not bool(kept.any()):
        return q, 0
    ceiling = float(norms[kept].max())  # the largest residual the weights still accept
    part = batch[lost]

    def judged(r: Tensor) -> tuple[Tensor, Tensor]:
        """Per lost frame: its poses off the accepted ones, and its cost truncated there."""
        pair_norms = r.norm(dim=-1)
        off = ((pair_norms > ceiling) & part.mask).sum(dim=1)
        return off, (pair_norms.clamp(max=ceiling).square() * part.mask).sum(dim=1)

    off_before, best_cost = judged(residual[lost])
    best_q = q[lost]
    after = torch.searchsorted(fitting, lost).clamp(max=len(fitting) - 1)
    before = (after - 1).clamp(min=0)
    for neighbour in (fitting[before], fitting[after]):
        candidate = solve_ik(chain, part, q[neighbour], RESCUE_IK_ITERATIONS, pos_scale, rot_scale)
        with torch.no_grad():
            pred = chain(*chain_arguments(candidate, part))
        off, cost = judged(pose_residual(pred, part.world, part.mask, pos_scale, rot_scale))
        # taken back only when fewer of the frame's poses are then off the accepted ones: a
        # frame whose wrong pose stays wrong stays as the weighted fit left it
        better = (off < off_before) & (cost < best_cost)
        best_q = torch.where(better[:, None], candidate, best_q)
        best_cost = torch.where(better, cost, best_cost)
    changed = (best_q != q[lost]).any(dim=1)
    out = q.clone()
    out[lost] = best_q
    return out, int(changed.sum())


def _moves(chain, mask: Tensor) -> Tensor:
    """``(m, n)`` the measured pairs whose pose depends on the frame's angles.

    The anchor's and a static root's do not: a frame that measures only them fits whatever its
    angles, so its angles are no start for a neighbour.
    """
    moving = mask.clone()
    anchor, root = getattr(chain, "anchor", None), getattr(chain, "static_root", None)
    if anchor is not None:
        moving[:, anchor] = False
    if root:
        moving[:, list(chain.bodies).index(root)] = False
    return moving
