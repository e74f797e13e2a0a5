"""Per-frame inverse kinematics with the geometry held fixed (batched Levenberg-Marquardt).

Each frame's joint coordinates are independent given the geometry, so the normal equations are
``(b, n_dof, n_dof)`` blocks solved all at once. Jacobians by q are propagated along the chain's
tree (:mod:`kinid.identify.refinement.geometry_jacobian`; forward-mode AD for chains it does not
cover).
"""

from __future__ import annotations

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.metrics import DEFAULT_POS_SCALE, DEFAULT_ROT_SCALE, pose_residual
from kinid.identify.refinement.forward_ad import chain_arguments, forward_jacobian
from kinid.identify.refinement.geometry_jacobian import residual_jacobians

__all__ = ["solve_ik", "forward_jacobian"]  # forward_jacobian: re-exported from forward_ad


def solve_ik(
    chain,
    batch: Batch,
    q0: Tensor,
    iterations: int = 50,
    pos_scale: float = DEFAULT_POS_SCALE,
    rot_scale: float = DEFAULT_ROT_SCALE,
    tolerance: float = 1e-12,
    chunk: int = 20000,
) -> Tensor:
    """Joint coordinates minimising the scaled pose residual of every frame of ``batch``.

    Frames are solved ``chunk`` at a time, so memory stays bounded on long recordings.

    Args:
        chain: The :class:`kinid.identify.chain.TrackedChain` (its geometry is not changed).
        batch: The frames.
        q0: ``(b, n_dof)`` or ``(n_dof,)`` start.
        iterations: Most LM iterations.
        pos_scale: Position residual scale (metres).
        rot_scale: Rotation residual scale (radians).
        tolerance: Stop when no frame's cost improves by more than this fraction.
        chunk: Most frames solved at once.

    Returns:
        ``(b, n_dof)`` coordinates (detached).
    """
    b = len(batch)
    start = q0.detach().to(batch.world.dtype).expand(b, -1)
    if b > chunk:
        parts = []
        for first in range(0, b, chunk):
            rows = slice(first, min(first + chunk, b))
            part = solve_ik(
                chain, batch[rows], start[rows], iterations, pos_scale, rot_scale, tolerance, chunk
            )
            parts.append(part)
        return torch.cat(parts)
    with torch.no_grad():
        q = start.clone()
        n_dof = q.shape[1]

        def residual(qq: Tensor) -> Tensor:
            pred = chain(*chain_arguments(qq, batch))
            return pose_residual(pred, batch.world, batch.mask, pos_scale, rot_scale).flatten(1)

        no_theta = q.new_zeros(0)

        def jacobian(qq: Tensor) -> Tensor:  # by q alone, along the tree (AD where it cannot)
            scales = (pos_scale, rot_scale)
            return residual_jacobians(chain, [], no_theta, qq, batch, None, *scales)[2]

        damping = torch.full((b,), 1e-3, dtype=q.dtype, device=q.device)
        r = residual(q)
        cost = r.square().sum(1)
        eye = torch.eye(n_dof, dtype=q.dtype, device=q.device)
        for _ in range(iterations):
            jac = jacobian(q)  # (b, k, n_dof)
            normal = jac.transpose(1, 2) @ jac
            grad = (jac.transpose(1, 2) @ r.unsqueeze(-1)).squeeze(-1)
            scale = normal.diagonal(dim1=1, dim2=2).clamp(min=1e-12)
            system = normal + damping[:, None, None] * torch.diag_embed(scale) + 1e-12 * eye
            step = torch.linalg.solve(system, -grad)
            q_new = q + step
            r_new = residual(q_new)
            cost_new = r_new.square().sum(1)
            better = cost_new < cost
            gain = torch.where(better, (cost - cost_new) / cost.clamp(min=1e-300), 0.0)
            tiny_step = step.abs().amax(1) <= 1e-12 * (1.0 + q.abs().amax(1))
            converged = (better & (gain < tolerance)) | tiny_step | (cost <= 1e-300)
            q = torch.where(better[:, None], q_new, q)
            r = torch.where(better[:, None], r_new, r)
            cost = torch.where(better, cost_new, cost)
            damping = torch.where(better, damping / 3.0, damping * 4.0).clamp(1e-9, 1e12)
            if bool(converged.all()):
                break
        return q
