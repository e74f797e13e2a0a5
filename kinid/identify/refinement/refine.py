"""Second-order refinement: Levenberg-Marquardt over the geometry and every frame's angles.

After the autoencoder, the geometry θ and the per-frame coordinates q_f are refined jointly on the
scaled pose residual. Given θ the frames are independent, so the normal equations have an
arrow structure: small ``(n_dof, n_dof)`` blocks per frame, one ``(p, p)`` block for θ and the
couplings between them. The frame blocks are eliminated (Schur complement), the reduced system in
θ is solved, and the frame steps follow by back-substitution. The Jacobians follow the chain's
tree: each parameter's local derivative, carried to the tracked bodies below it
(:mod:`kinid.identify.refinement.geometry_jacobian`). Pairs whose residual
is far above the typical one are down-weighted (Huber weights, iteratively reweighted). The
iteration stops on a convergence test, not a fixed count: once even an undamped step would gain
less than a small fraction of the residual variance
(:func:`kinid.identify.refinement.arrow.newton_decrement`).
At such a point the frames left out as outliers are restarted from their neighbours' angles
(:mod:`kinid.identify.refinement.frame_rescue`) and the weights renewed; the iteration goes on if
that
changed the optimum. Settings and outcome: :mod:`kinid.identify.refinement.refine_settings`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.metrics import pose_residual
from kinid.identify.refinement.anderson import Anderson
from kinid.identify.refinement.arrow import (
    Normal,
    coupling,
    newton_decrement,
    scaled_norm,
    solve_arrow,
    uncertainty,
)
from kinid.identify.refinement.forward_ad import FORWARD_AD, chain_arguments
from kinid.identify.refinement.frame_rescue import rescue_frames
from kinid.identify.refinement.geometry_jacobian import entries_per_frame, residual_jacobian_blocks
from kinid.identify.refinement.refine_settings import RefineOutcome, RefineSettings
from kinid.identify.refinement.residual_weights import residual_dof, robust_weights

__all__ = ["RefineSettings", "RefineOutcome", "refine"]


MAX_REFRESHES = 5
"""Times the frozen robust weights are renewed at a converged point before it is kept."""
STRAIGHT = 0.05
"""Acceleration-to-speed ratio of an accepted step below which the geodesic term is dropped."""
MAX_ATTEMPTS = 30
"""Damping increases tried per iteration before the point counts as a minimum."""
DAMPING_UP = 2.0
DAMPING_DOWN = 3.0
"""Damping factors on a rejected and an accepted step (slow decrease: "delayed gratification")."""


def refine(
    chain,
    params: list[torch.nn.Parameter],
    batch: Batch,
    q: Tensor,
    settings: RefineSettings | None = None,
) -> tuple[Tensor, RefineOutcome]:
    """Refine ``params`` (in place) and the coordinates ``q`` of the frames of ``batch``.

    Args:
        chain: The :class:`kinid.identify.chain.TrackedChain`.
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
    per_frame = entries_per_frame(chain, params, n_dof)
    chunk = max(1, settings.chunk_elements // max(1, per_frame))
    pieces = [slice(i, min(i + chunk, m)) for i in range(0, m, chunk)]

    def pack(theta_vec: Tensor, q_mat: Tensor) -> Tensor:
        return torch.cat([theta_vec, q_mat.reshape(-1)])

    def unpack(vector: Tensor) -> list[Tensor]:
        return [v.reshape(s) for v, s in zip(vector.split(sizes), shapes, strict=True)]

    def residual(theta_vec: Tensor, q_mat: Tensor, part: Batch) -> Tensor:
        state = dict(zip(names, unpack(theta_vec), strict=True))
        pred = torch.func.functional_call(chain, state, chain_arguments(q_mat, part))
        return pose_residual(pred, part.world, part.mask, settings.pos_scale, settings.rot_scale)

    def all_residuals(theta_vec: Tensor, q_mat: Tensor) -> Tensor:
        return torch.cat([residual(theta_vec, q_mat[s], batch[s]) for s in pieces])

    def weights_of(r: Tensor) -> Tensor:
        return robust_weights(r, batch.mask, settings.huber, settings.reject, settings.per_body)

    def weighted_on(s: slice, weights: Tensor):
        """The weighted, flattened ``(c, k)`` residual of the frames ``s`` as a function."""
        part, sqrt_w = batch[s], weights[s].sqrt().unsqueeze(-1)

        def weighted(tt: Tensor, qq: Tensor) -> Tensor:
            return (residual(tt, qq, part) * sqrt_w).reshape(qq.shape[0], -1)

        return weighted

    def curvature_gradient(theta_vec, q_mat, weights, step_t, step_q, normal) -> tuple[Tensor, ...]:
        """``Jᵀ r_vv`` for the second directional derivative of the residual along the step.

        ``r_vv ≈ (2/h)·((r(x + h·δ) - r(x))/h - J·δ)``: one more residual, and the products with
        the Jacobians the normal equations kept (``normal.jacobians``), or else one forward-mode
        and one reverse-mode product.
        """
        h = 0.1
        g_t = torch.zeros_like(theta_vec)
        g_q = []
        kept = normal.jacobians or [None] * len(pieces)
        for s, jacobians in zip(pieces, kept, strict=True):
            weighted = weighted_on(s, weights)
            ahead = weighted(theta_vec + h * step_t, q_mat[s] + h * step_q[s])
            if jacobians is not None:
                jv = jacobians.apply(step_t, step_q[s])
                r_vv = (2.0 / h) * ((ahead - jacobians.residual) / h - jv)
                part_t, part_q = jacobians.apply_transpose(r_vv)
                g_t += part_t
                g_q.append(part_q)
                continue
            with FORWARD_AD:
                r0, jv = torch.func.jvp(weighted, (theta_vec, q_mat[s]), (step_t, step_q[s]))
            r_vv = (2.0 / h) * ((ahead - r0) / h - jv)
            with torch.enable_grad():
                _, pull = torch.func.vjp(weighted, theta_vec, q_mat[s])
                part_t, part_q = pull(r_vv)
            g_t += part_t
            g_q.append(part_q)
        return g_t, torch.cat(g_q)

    def normal_equations(theta_vec: Tensor, q_mat: Tensor, weights: Tensor) -> Normal:
        u, w, g_q, scores = [], [], [], []
        v = torch.zeros(n_theta, n_theta, dtype=theta.dtype, device=theta.device)
        chunks = residual_jacobian_blocks(
            chain,
            params,
            theta_vec,
            q_mat,
            batch,
            pieces,
            weights.sqrt().unsqueeze(-1),
            settings.pos_scale,
            settings.rot_scale,
        )
        keep = settings.geodesic and m * per_frame <= settings.keep_elements
        kept = []
        for jacobian in chunks:
            terms = jacobian.normal_terms()
            u.append(terms.u)
            w.append(terms.w)
            v += terms.v
            g_q.append(terms.g_q)
            scores.append(terms.scores)
            if keep:
                kept.append(jacobian)
        scores_t = torch.cat(scores)
        return Normal(
            torch.cat(u),
            torch.cat(w),
            v,
            torch.cat(g_q),
            scores_t.sum(0),
            scores_t,
            jacobians=kept if keep else None,
        )

    def minimize(theta: Tensor, q: Tensor):
        """Levenberg-Marquardt with geodesic acceleration at the current scales."""
        r = all_residuals(theta, q)
        weights = weights_of(r)
        cost = float((weights.unsqueeze(-1) * r.square()).sum())
        cost_first = cost
        dof = residual_dof(chain, batch, r, n_theta, n_dof)
        damping = 1e-3
        current = None  # the normal equations at the current point, when computed
        eye_q = 1e-12 * torch.eye(n_dof, dtype=theta.dtype, device=theta.device)
        eye_t = 1e-9 * torch.eye(n_theta, dtype=theta.dtype, device=theta.device)
        converged = False
        reweighting, geodesic = True, settings.geodesic
        accelerate: Anderson | None = None
        refreshes = 0

        def settled(normal: Normal, at_cost: float) -> bool:
            # converged once even an undamped step would gain less than a small fraction of
            # the residual variance (a flat valley's damped steps gain little each while the
            # minimum is still standard errors away)
            remaining = newton_decrement(normal, eye_q, eye_t)
            return remaining < settings.chi2_tolerance * at_cost / dof

        rest = False  # no progress left under the current weights
        for _ in range(settings.max_iterations - outcome.iterations):
            if current is None and not rest:  # at rest the weights are renewed first
                current = normal_equations(theta, q, weights)
            if rest or (not reweighting and settled(current, cost)):
                if refreshes < MAX_REFRESHES and n_dof > 0:
                    # frames left out because their angles are lost, not their poses wrong
                    for param, value in zip(params, unpack(theta), strict=True):
                        param.copy_(value)
                    q, rescued = rescue_frames(
                        chain, batch, q, r, weights, settings.pos_scale, settings.rot_scale
                    )
                    outcome.rescued_frames += rescued
                    if rescued:
                        r = all_residuals(theta, q)
                # the weights of the residuals here, not where they were frozen: identical
                # data must give one answer whatever path the iteration took to it
                weights = weights_of(r)
                cost = float((weights.unsqueeze(-1) * r.square()).sum())
                current = normal_equations(theta, q, weights)
                if refreshes >= MAX_REFRESHES or settled(current, cost):
                    converged = True
                    break
                refreshes, rest = refreshes + 1, False
                accelerate = None  # a new objective: the extrapolation's history is stale
            u, w, v, g_q, g_t = current.u, current.w, current.v, current.g_q, current.g_t
            accepted = False
            scale_t, scale_q = v.diagonal(), u.diagonal(dim1=1, dim2=2)
            for _attempt in range(MAX_ATTEMPTS):
                u_d = u + damping * torch.diag_embed(scale_q) + eye_q
                v_d = v + damping * torch.diag(scale_t) + eye_t
                u_inv_wt = torch.linalg.solve(u_d, w.transpose(1, 2))  # (m, d, p)
                schur = v_d - coupling(w, u_inv_wt)
                system = (u_d, w, u_inv_wt, schur)
                step_t, step_q = solve_arrow(system, g_t, g_q)
                ratio = 0.0
                if geodesic:
                    # geodesic acceleration (Transtrum & Sethna): follow the curved valley
                    curv_t, curv_q = curvature_gradient(theta, q, weights, step_t, step_q, current)
                    accel_t, accel_q = solve_arrow(system, curv_t, curv_q)
                    speed = scaled_norm(step_t, step_q, scale_t, scale_q)
                    ratio = scaled_norm(accel_t, accel_q, scale_t, scale_q) / max(speed, 1e-300)
                    if 2.0 * ratio > 0.75:
                        damping = min(damping * DAMPING_UP, 1e12)
                        continue
                    step_t, step_q = step_t + 0.5 * accel_t, step_q + 0.5 * accel_q
                theta_new, q_new = theta + step_t, q + step_q
                r_new = all_residuals(theta_new, q_new)
                cost_new = float((weights.unsqueeze(-1) * r_new.square()).sum())
                if math.isfinite(cost_new) and cost_new < cost:
                    accepted = True
                    break
                damping = min(damping * DAMPING_UP, 1e12)
            outcome.iterations += 1
            if not accepted:
                rest = True  # no descent left at any damping: a minimum
                continue
            if accelerate is None and not reweighting and settings.anderson:
                # the objective is fixed from here on: extrapolate the late, linear steps
                metric = torch.cat([scale_t, scale_q.reshape(-1)]).clamp(min=1e-30).sqrt()
                accelerate = Anderson(metric)
            if accelerate is not None:
                proposal = accelerate.propose(pack(theta, q), pack(theta_new, q_new))
                if proposal is not None:
                    theta_aa, q_aa = proposal[:n_theta], proposal[n_theta:].view_as(q)
                    r_aa = all_residuals(theta_aa, q_aa)
                    cost_aa = float((weights.unsqueeze(-1) * r_aa.square()).sum())
                    if math.isfinite(cost_aa) and cost_aa < cost_new:
                        theta_new, q_new, r_new, cost_new = theta_aa, q_aa, r_aa, cost_aa
                        outcome.accelerated += 1
            gain = (cost - cost_new) / max(cost, 1e-300)
            theta, q, r = theta_new, q_new, r_new
            current = None
            damping = max(damping / DAMPING_DOWN, 1e-12)
            geodesic = geodesic and ratio >= STRAIGHT
            if reweighting:
                # iteratively reweighted; then the weights stay, so the objective is fixed and
                # the convergence test is meaningful (a hard rejection threshold can cycle)
                weights = weights_of(r)
                cost = float((weights.unsqueeze(-1) * r.square()).sum())
                reweighting = outcome.iterations < settings.reweight_iterations
            else:
                cost = cost_new
            outcome.history.append(cost)
            if settings.progress is not None:
                settings.progress(outcome.iterations, cost)
            tiny = float(step_t.abs().max()) <= 1e-12 * (1.0 + float(theta.abs().max()))
            exact = cost <= 1e-24 * max(cost_first, 1.0)
            if exact:
                converged = True
                break
            rest = gain < settings.tolerance or tiny  # no progress that matters, no step left
        return theta, q, r, weights, cost, current, converged or rest

    with torch.no_grad():
        start = all_residuals(theta, q)
        start_weights = weights_of(start)
        outcome.cost_start = float((start_weights.unsqueeze(-1) * start.square()).sum())
        theta, q, r, weights, cost, current, outcome.converged = minimize(theta, q)
        if current is None:
            current = normal_equations(theta, q, weights)
        outcome.covariance, outcome.null_space = uncertainty(current)
        for param, value in zip(params, unpack(theta), strict=True):
            param.copy_(value)
        outcome.cost_end = cost
        informative = batch.mask & (r.norm(dim=-1) > 1e-6)
        outcome.dof = residual_dof(chain, batch, r, n_theta, n_dof)
        if bool(informative.any()):
            outcome.downweighted = float((weights[informative] < 1.0).double().mean())
        outcome.weights = weights
    return q, outcome
