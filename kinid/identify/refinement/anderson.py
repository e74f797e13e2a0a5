"""Anderson acceleration of a linearly converging iteration (the refinement's late steps).

Gauss-Newton converges only linearly when the residuals are large (real data: model error, not
noise) along directions the data determine weakly: on the real hand each late step took about 80 %
of the remaining decrease, and 34 steps stopped short of the optimum. Such an iteration
``x → g(x)`` is nearly an affine map there, and Anderson's method (Walker & Ni, "Anderson
acceleration for fixed-point iterations", SIAM J. Numer. Anal. 2011) extrapolates it from the last
few steps: with the steps ``f_i = g(x_i) - x_i`` it picks the combination of recent differences
that best cancels the newest step and proposes

    x_AA = x_k + f_k - (ΔX + ΔF) γ,   γ = argmin ‖f_k - ΔF γ‖.

The caller keeps the proposal only when it lowers the cost below the plain step's, so the
acceleration can never make the iteration worse. Vectors are compared in a fixed diagonal metric
(the normal matrix's diagonal when the acceleration starts), so that angles in radians, points in
metres and per-frame coordinates weigh by their curvature, not their units.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["ANDERSON_MEMORY", "Anderson"]

ANDERSON_MEMORY = 5
"""Steps the acceleration combines."""
_RIDGE = 1e-10
"""Relative ridge on the small least-squares problem (nearly parallel steps)."""


class Anderson:
    """Proposes extrapolated points from the iteration's history.

    Args:
        metric: ``(n,)`` positive scale of each coordinate (fixed for the whole history).
        memory: Most recent steps combined.
    """

    def __init__(self, metric: Tensor, memory: int = ANDERSON_MEMORY) -> None:
        self.metric = metric
        self.memory = memory
        self._points: list[Tensor] = []
        self._steps: list[Tensor] = []

    def propose(self, x: Tensor, g_x: Tensor) -> Tensor | None:
        """Record the step ``x → g_x`` and return the extrapolated point, or None.

        None until two steps are known, or when the history is degenerate (no finite solution).
        """
        self._points.append(x * self.metric)
        self._steps.append((g_x - x) * self.metric)
        del self._points[: -self.memory - 1]
        del self._steps[: -self.memory - 1]
        if len(self._points) < 2:
            return None
        d_x = _differences(self._points)
        d_f = _differences(self._steps)
        gram = d_f.T @ d_f
        ridge = _RIDGE * float(gram.diagonal().max().clamp(min=1e-300))
        eye = ridge * _eye_like(gram)
        try:
            gamma = torch.linalg.solve(gram + eye, d_f.T @ self._steps[-1])
        except RuntimeError:  # singular even with the ridge
            return None
        proposal = self._points[-1] + self._steps[-1] - (d_x + d_f) @ gamma
        if not bool(proposal.isfinite().all()):
            return None
        return proposal / self.metric


def _differences(vectors: list[Tensor]) -> Tensor:
    """``(n, k - 1)`` consecutive differences of ``k`` vectors as columns."""
    return torch.stack([b - a for a, b in zip(vectors[:-1], vectors[1:], strict=True)], dim=1)


def _eye_like(matrix: Tensor) -> Tensor:
    return torch.eye(matrix.shape[0], dtype=matrix.dtype, device=matrix.device)
