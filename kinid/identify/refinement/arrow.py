"""The refinement's arrow-structured Gauss-Newton system: solving it, and its covariance.

Given the geometry θ the frames are independent, so the normal matrix is an arrow: small
``(d, d)`` blocks per frame, one ``(p, p)`` block for θ and the couplings between them. The frame
blocks are eliminated (Schur complement), the reduced system in θ is solved, and the frame steps
follow by back-substitution (:mod:`kinid.identify.refinement.refine`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = [
    "NULL_RTOL",
    "Normal",
    "coupling",
    "newton_decrement",
    "scaled_norm",
    "solve_arrow",
    "solve_blocks",
    "uncertainty",
]

NULL_RTOL = 1e-10
"""Eigenvalues of the reduced normal matrix below this fraction of the largest count as zero."""


@dataclass
class Normal:
    """The arrow-structured Gauss-Newton system at one point, frames in chunks."""

    u: Tensor  # (m, d, d) frame blocks
    w: Tensor  # (m, p, d) couplings
    v: Tensor  # (p, p) geometry block
    g_q: Tensor  # (m, d) frame gradients
    g_t: Tensor  # (p,) geometry gradient
    scores: Tensor  # (m, p) per-frame geometry scores (for the sandwich covariance)
    jacobians: list | None = None  # per chunk its ChunkJacobian (jacobian_blocks), when kept


def solve_blocks(u: Tensor, rhs: Tensor) -> Tensor:
    """``U_f⁻¹ · rhs_f`` for every frame block, by a pseudo-inverse where a block is singular.

    A frame block singular at working precision (a frame whose weights all but vanished on a
    badly fitting calibration) used to stop the run in ``torch.linalg.solve``; those frames get
    the pseudo-inverse's least-norm solution, the others the solve's as before, bit for bit.
    """
    out, info = torch.linalg.solve_ex(u, rhs)
    bad = info != 0
    if bool(bad.any()):
        out = out.clone()
        out[bad] = torch.linalg.pinv(u[bad], hermitian=True) @ rhs[bad]
    return out


def solve_arrow(system, grad_t: Tensor, grad_q: Tensor) -> tuple[Tensor, Tensor]:
    """Solve the damped arrow system for the gradients ``(g_θ, g_q)`` by its Schur complement.

    Args:
        system: ``(U_d, W, U_d⁻¹Wᵀ, S)``: damped frame blocks, couplings, their product and the
            damped Schur complement of the geometry.
        grad_t: ``(p,)`` geometry gradient.
        grad_q: ``(m, d)`` frame gradients.

    Returns:
        The steps ``(δθ, δq)`` solving ``H δ = -g``.
    """
    u_d, w, u_inv_wt, schur = system
    u_inv_g = solve_blocks(u_d, grad_q.unsqueeze(-1))  # (m, d, 1)
    rhs = -grad_t + (w @ u_inv_g).squeeze(-1).sum(0)
    step_t = torch.linalg.solve(schur, rhs)
    correction = (u_inv_wt @ step_t.unsqueeze(-1)).squeeze(-1)
    return step_t, -(u_inv_g.squeeze(-1) + correction)


def newton_decrement(normal: Normal, eye_q: Tensor, eye_t: Tensor) -> float:
    """The cost decrease an undamped Gauss-Newton step from this point would give.

    ``gᵀ H⁻¹ g`` for the arrow system ``H`` (regularised by ``eye_q``, ``eye_t``): divided by the
    residual variance it is the squared distance to the minimum of the local quadratic model in
    standard errors, so it measures how far the estimate still is from converged, however strong
    the damping of the steps that got it there.

    Args:
        normal: The normal equations at the point.
        eye_q: ``(d, d)`` regularisation of the frame blocks.
        eye_t: ``(p, p)`` regularisation of the geometry block.

    Returns:
        The predicted decrease of the cost (non-negative up to rounding).
    """
    u_d, v_d = normal.u + eye_q, normal.v + eye_t
    u_inv_wt = solve_blocks(u_d, normal.w.transpose(1, 2))
    system = (u_d, normal.w, u_inv_wt, v_d - coupling(normal.w, u_inv_wt))
    step_t, step_q = solve_arrow(system, normal.g_t, normal.g_q)
    return -float(normal.g_t @ step_t + (normal.g_q * step_q).sum())


def scaled_norm(step_t: Tensor, step_q: Tensor, scale_t: Tensor, scale_q: Tensor) -> float:
    """Norm of a step in the metric of the normal matrix's diagonal."""
    return float(((step_t.square() * scale_t).sum() + (step_q.square() * scale_q).sum()).sqrt())


def uncertainty(normal: Normal) -> tuple[Tensor, Tensor]:
    """Robust covariance of θ and the directions the data leave free, at the optimum.

    The covariance is the sandwich ``H⁺ (Σ_f s_f s_fᵀ) H⁺`` with the frame angles profiled out:
    ``H`` is the reduced Gauss-Newton matrix (the Schur complement) and ``s_f`` the reduced
    per-frame score, both from the weighted residual and its Jacobians; frames are treated as
    independent, residuals within a frame are not, which is what the lever arm of the anchor's
    noise makes them. The free directions are ``H``'s eigenvectors with eigenvalues below
    :data:`NULL_RTOL` of the largest: gauges (which change no prediction) and, when the data
    cannot determine the geometry, physical directions too. ``H⁺`` gives both zero variance, so
    :func:`kinid.identify.uncertainty.standard_errors.joint_std` checks which reported quantities
    move along them.

    Returns:
        ``(p, p)`` covariance and ``(p, k)`` orthonormal free directions.
    """
    n_dof = normal.u.shape[-1]
    u = normal.u + 1e-12 * torch.eye(n_dof, dtype=normal.u.dtype, device=normal.u.device)
    u_inv_wt = solve_blocks(u, normal.w.transpose(1, 2))  # (m, d, p)
    hessian = normal.v - coupling(normal.w, u_inv_wt)
    reduced = u_inv_wt.transpose(1, 2) @ normal.g_q.unsqueeze(-1)
    scores = normal.scores - reduced.squeeze(-1)
    values, vectors = torch.linalg.eigh(0.5 * (hessian + hessian.T))
    kept = values > NULL_RTOL * values.abs().max().clamp(min=1e-300)
    basis = vectors[:, kept]
    bread = (basis / values[kept]) @ basis.T  # the pseudo-inverse of H
    return bread @ (scores.T @ scores) @ bread, vectors[:, ~kept]


def coupling(w: Tensor, u_inv_wt: Tensor) -> Tensor:
    """``Σ_f W_f U_f⁻¹ W_fᵀ``, ``(p, p)``, from ``W`` ``(m, p, d)`` and ``U⁻¹Wᵀ`` ``(m, d, p)``.

    One matrix product (an ``einsum`` over the frames took three times as long).
    """
    p = w.shape[1]
    return w.permute(1, 0, 2).reshape(p, -1) @ u_inv_wt.reshape(-1, p)
