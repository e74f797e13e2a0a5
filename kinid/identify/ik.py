"""Per-frame inverse kinematics with the geometry held fixed (batched Levenberg-Marquardt).

Each frame's joint coordinates are independent given the geometry, so the normal equations are
``(b, n_dof, n_dof)`` blocks solved all at once. Jacobians come from forward-mode AD, one
Jacobian-vector product per DOF over the whole batch.
"""

from __future__ import annotations

import threading

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.metrics import DEFAULT_POS_SCALE, DEFAULT_ROT_SCALE, pose_residual

__all__ = ["solve_ik", "forward_jacobian"]

_FORWARD_AD = threading.Lock()
"""Forward-mode AD keeps process-wide state: runs in threads (``kinid compare`` with a thread
pool) take turns."""


def forward_jacobian(fn, x: Tensor, chunk: int | None = None) -> Tensor:
    """Jacobian of ``fn`` by forward-mode AD: one batched Jacobian-vector product per column.

    The columns' tangents are pushed through ``fn`` together (``torch.func.vmap`` over the
    tangents, ``chunk`` at a time), which costs one batched pass instead of one pass per column.
    A function that cannot be vmapped (e.g. a third-party joint type with data-dependent Python
    control flow) falls back to one pass per column, with the same result.

    Args:
        fn: Maps ``x`` to an ``(m, k)`` residual.
        x: ``(m, d)`` per-frame coordinates (row ``i`` of the output depends only on row ``i``)
            or a ``(p,)`` parameter vector shared by all rows.
        chunk: Most columns per batched pass (all when None).

    Returns:
        ``(m, k, d)`` or ``(m, k, p)``: the derivative of each residual row by each column.
    """
    n = x.shape[-1]
    tangents = torch.zeros((n, *x.shape), dtype=x.dtype, device=x.device)
    tangents.view(n, -1, n)[:, :, :] = torch.eye(n, dtype=x.dtype, device=x.device).unsqueeze(1)

    def push(tangent: Tensor) -> Tensor:
        return torch.func.jvp(fn, (x,), (tangent,))[1]

    with _FORWARD_AD:
        try:
            columns = torch.func.vmap(push, chunk_size=chunk)(tangents)  # (n, m, k)
        except RuntimeError:
            columns = torch.stack([push(t) for t in tangents])
    return columns.movedim(0, -1)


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
            pred = chain(qq, batch.anchor)
            return pose_residual(pred, batch.world, batch.mask, pos_scale, rot_scale).flatten(1)

        damping = torch.full((b,), 1e-3, dtype=q.dtype, device=q.device)
        r = residual(q)
        cost = r.square().sum(1)
        eye = torch.eye(n_dof, dtype=q.dtype, device=q.device)
        for _ in range(iterations):
            jac = forward_jacobian(residual, q)  # (b, k, n_dof)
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
