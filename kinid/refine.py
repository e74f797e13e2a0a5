"""Second-order refinement: Levenberg-Marquardt over the geometry and every frame's angles.

After the autoencoder, the geometry θ and the per-frame coordinates q_f are refined jointly on the
scaled pose residual. Given θ the frames are independent, so the normal equations have an
arrow structure: small ``(n_dof, n_dof)`` blocks per frame, one ``(p, p)`` block for θ and the
couplings between them. The frame blocks are eliminated (Schur complement), the reduced system in
θ is solved, and the frame steps follow by back-substitution. Jacobians come from forward-mode AD
(one Jacobian-vector product per parameter or DOF over all frames at once). Pairs whose residual
is far above the typical one are down-weighted (Huber weights, iteratively reweighted), and the
iteration stops on a convergence test, not a fixed count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from kinid.dataset import Batch
from kinid.ik import forward_jacobian
from kinid.metrics import pose_residual

__all__ = ["RefineSettings", "RefineOutcome", "refine"]


@dataclass
class RefineSettings:
    """Settings of the refinement.

    Attributes:
        max_iterations: Most LM iterations.
        tolerance: Stop when an accepted step lowers the cost by less than this fraction.
        huber: Residual norm (in loss units, per pair) above ``huber × median`` gets weight
            ``huber × median / norm``; 0 disables the robust weights.
        pos_scale: Position residual scale (metres).
        rot_scale: Rotation residual scale (radians).
    """

    max_iterations: int = 100
    tolerance: float = 1e-10
    huber: float = 3.0
    pos_scale: float = 1e-3
    rot_scale: float = math.radians(0.25)


@dataclass
class RefineOutcome:
    """What the refinement did.

    Attributes:
        iterations: LM iterations run.
        cost_start: Weighted cost before.
        cost_end: Weighted cost after.
        converged: Whether the convergence test was met.
        downweighted: Share of (frame, body) pairs with a robust weight below 1.
        history: Cost after each iteration.
        covariance: See the attribute docstring.
    """

    iterations: int = 0
    cost_start: float = math.nan
    cost_end: float = math.nan
    converged: bool = False
    downweighted: float = 0.0
    history: list[float] = field(default_factory=list)
    covariance: Tensor | None = None
    """Sandwich covariance of the flattened geometry at the optimum (gauge directions are
    arbitrary; only gauge-free functions of it are meaningful)."""


def _residuals(chain, names, values, q, batch, settings) -> Tensor:
    state = dict(zip(names, values, strict=True))
    pred = torch.func.functional_call(chain, state, (q, batch.anchor))
    res = pose_residual(pred, batch.world, batch.mask, settings.pos_scale, settings.rot_scale)
    return res  # (m, n, 12)


def _weights(residual: Tensor, mask: Tensor, huber: float) -> Tensor:
    norms = residual.norm(dim=-1)  # (m, n)
    informative = mask & (norms > 1e-6)  # the anchor's pairs are reproduced (to rounding)
    if huber <= 0 or not bool(informative.any()):
        return mask.to(residual.dtype)
    threshold = huber * norms[informative].median().clamp(min=1e-12)
    weights = torch.where(norms > threshold, threshold / norms.clamp(min=1e-30), 1.0)
    return weights * mask.to(residual.dtype)


def refine(
    chain,
    params: list[torch.nn.Parameter],
    batch: Batch,
    q: Tensor,
    settings: RefineSettings | None = None,
) -> tuple[Tensor, RefineOutcome]:
    """Refine ``params`` (in place) and the coordinates ``q`` of the frames of ``batch``.

    Args:
        chain: The :class:`kinid.chain.TrackedChain`.
        params: The geometry parameters to refine (members of ``chain``).
        batch: The frames (normally all training frames).
        q: ``(m, n_dof)`` starting coordinates (e.g. the encoder's).
        settings: Refinement settings.

    Returns:
        The refined ``(m, n_dof)`` coordinates and the outcome.
    """
    settings = settings or RefineSettings()
    lookup = {id(p): name for name, p in chain.named_parameters()}
    names = [lookup[id(p)] for p in params]
    sizes = [p.numel() for p in params]
    shapes = [p.shape for p in params]
    theta = torch.cat([p.detach().reshape(-1) for p in params])
    q = q.detach().to(theta.dtype).clone()
    m, n_dof, n_theta = q.shape[0], q.shape[1], theta.numel()
    outcome = RefineOutcome()

    def unpack(vector: Tensor) -> list[Tensor]:
        return [v.reshape(s) for v, s in zip(vector.split(sizes), shapes, strict=True)]

    def residual(theta_vec: Tensor, q_mat: Tensor) -> Tensor:
        return _residuals(chain, names, unpack(theta_vec), q_mat, batch, settings)

    def jacobians(theta_vec: Tensor, q_mat: Tensor, r_now: Tensor, w_now: Tensor):
        """Weighted residual ``(m, k)`` and Jacobians by q ``(m, k, d)`` and θ ``(m, k, p)``."""
        sqrt_w = w_now.sqrt().unsqueeze(-1)

        def weighted(tt: Tensor, qq: Tensor) -> Tensor:
            return (residual(tt, qq) * sqrt_w).reshape(m, -1)

        rw = (r_now * sqrt_w).reshape(m, -1)
        jq = forward_jacobian(lambda qq: weighted(theta_vec, qq), q_mat)
        jt = forward_jacobian(lambda tt: weighted(tt, q_mat), theta_vec)
        return rw, jq, jt

    with torch.no_grad():
        r = residual(theta, q)
        weights = _weights(r, batch.mask, settings.huber)
        cost = float((weights.unsqueeze(-1) * r.square()).sum())
        outcome.cost_start = cost
        damping = 1e-3
        current = None  # Jacobians at the current point, when computed
        for _ in range(settings.max_iterations):
            current = jacobians(theta, q, r, weights)
            rw, jq, jt = current
            u = jq.transpose(1, 2) @ jq  # (m, d, d)
            w = jt.transpose(1, 2) @ jq  # (m, p, d)
            v = torch.einsum("mkp,mkr->pr", jt, jt)  # (p, p)
            g_q = (jq.transpose(1, 2) @ rw.unsqueeze(-1)).squeeze(-1)  # (m, d)
            g_t = torch.einsum("mkp,mk->p", jt, rw)  # (p,)
            eye_q = 1e-12 * torch.eye(n_dof, dtype=u.dtype)
            eye_t = 1e-9 * torch.eye(n_theta, dtype=v.dtype)
            accepted = False
            for _attempt in range(12):
                u_d = u + damping * torch.diag_embed(u.diagonal(dim1=1, dim2=2)) + eye_q
                v_d = v + damping * torch.diag(v.diagonal()) + eye_t
                u_inv_wt = torch.linalg.solve(u_d, w.transpose(1, 2))  # (m, d, p)
                u_inv_g = torch.linalg.solve(u_d, g_q.unsqueeze(-1))  # (m, d, 1)
                schur = v_d - (w @ u_inv_wt).sum(0)
                rhs = -g_t + (w @ u_inv_g).squeeze(-1).sum(0)
                step_t = torch.linalg.solve(schur, rhs)
                step_q = -(u_inv_g.squeeze(-1) + (u_inv_wt @ step_t.unsqueeze(-1)).squeeze(-1))
                theta_new, q_new = theta + step_t, q + step_q
                r_new = residual(theta_new, q_new)
                cost_new = float((weights.unsqueeze(-1) * r_new.square()).sum())
                if math.isfinite(cost_new) and cost_new < cost:
                    accepted = True
                    break
                damping = min(damping * 10.0, 1e12)
            outcome.iterations += 1
            if not accepted:
                outcome.converged = True  # no descent left at any damping: a minimum
                break
            gain = (cost - cost_new) / max(cost, 1e-300)
            theta, q, r = theta_new, q_new, r_new
            current = None
            damping = max(damping / 10.0, 1e-12)
            weights = _weights(r, batch.mask, settings.huber)
            cost = float((weights.unsqueeze(-1) * r.square()).sum())
            outcome.history.append(cost)
            if gain < settings.tolerance:
                outcome.converged = True
                break
        if current is None:
            current = jacobians(theta, q, r, weights)
        outcome.covariance = _sandwich(*current)
        for param, value in zip(params, unpack(theta), strict=True):
            param.copy_(value)
        outcome.cost_end = cost
        informative = batch.mask & (r.norm(dim=-1) > 1e-6)
        if bool(informative.any()):
            outcome.downweighted = float((weights[informative] < 1.0).double().mean())
    return q, outcome


def _sandwich(rw: Tensor, jq: Tensor, jt: Tensor) -> Tensor:
    """Robust covariance ``H⁺ (Σ_f s_f s_fᵀ) H⁺`` of θ with the frame angles profiled out.

    ``H`` is the reduced Gauss-Newton matrix (the Schur complement) and ``s_f`` the reduced
    per-frame score, both from the weighted residual ``rw`` and its Jacobians at the optimum;
    frames are treated as independent, residuals within a frame are not, which is what the lever
    arm of the anchor's noise makes them.
    """
    n_dof = jq.shape[-1]
    u = jq.transpose(1, 2) @ jq + 1e-12 * torch.eye(n_dof, dtype=jq.dtype)
    w = jt.transpose(1, 2) @ jq
    u_inv_wt = torch.linalg.solve(u, w.transpose(1, 2))  # (m, d, p)
    hessian = torch.einsum("mkp,mkr->pr", jt, jt) - (w @ u_inv_wt).sum(0)
    score_t = torch.einsum("mkp,mk->mp", jt, rw)
    score_q = (jq.transpose(1, 2) @ rw.unsqueeze(-1)).squeeze(-1)  # (m, d)
    scores = score_t - (u_inv_wt.transpose(1, 2) @ score_q.unsqueeze(-1)).squeeze(-1)
    bread = torch.linalg.pinv(hessian, hermitian=True, rtol=1e-10)
    return bread @ (scores.T @ scores) @ bread
