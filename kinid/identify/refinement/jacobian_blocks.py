"""A chunk's residual Jacobians as per-body blocks over the columns that move each body.

A tracked body's 12 residual rows depend only on the parameters and coordinates of the local
transforms between it and the anchor (or the root): on a hand with two fingers, a fingertip's
rows read about a third of θ's columns. Kept as dense ``(c, k, p)`` matrices, the refinement's
normal equations multiply mostly zeros; :class:`ChunkJacobian` keeps one block per body (its
rows, its θ and q columns and their derivatives) and forms the normal equations' terms, and the
products the geodesic acceleration needs, block by block.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = ["BodyBlock", "ChunkJacobian", "NormalTerms"]


@dataclass(frozen=True, eq=False)
class BodyBlock:
    """The derivatives of some residual rows by the columns they depend on."""

    rows: slice
    """The rows (of the chunk's ``k``) the block covers."""
    theta: Tensor
    """``(s,)`` θ columns (distinct), long."""
    q: Tensor
    """``(t,)`` q columns (distinct), long."""
    jt: Tensor
    """``(c, len(rows), s)``."""
    jq: Tensor
    """``(c, len(rows), t)``."""


@dataclass(frozen=True)
class NormalTerms:
    """One chunk's share of the normal equations (:class:`~.arrow.Normal`)."""

    u: Tensor  # (c, d, d)
    w: Tensor  # (c, p, d)
    v: Tensor  # (p, p)
    g_q: Tensor  # (c, d)
    scores: Tensor  # (c, p): per frame rᵀ J_θ


@dataclass(frozen=True, eq=False)
class ChunkJacobian:
    """The weighted residual of a chunk of frames and its Jacobians, as blocks of rows.

    Rows in no block have zero derivatives (an anchored chain's anchor). Blocks cover disjoint
    rows.
    """

    residual: Tensor
    """``(c, k)`` weighted, flattened residual."""
    blocks: list[BodyBlock]
    widths: tuple[int, int]
    """``(p, d)``: θ's and q's column counts."""

    @classmethod
    def from_dense(cls, residual: Tensor, jt: Tensor, jq: Tensor) -> ChunkJacobian:
        """One block holding dense Jacobians (every row, every column)."""
        p, d = jt.shape[-1], jq.shape[-1]
        index = lambda n: torch.arange(n, device=jt.device)  # noqa: E731
        block = BodyBlock(slice(0, residual.shape[1]), index(p), index(d), jt, jq)
        return cls(residual, [block], (p, d))

    def dense(self) -> tuple[Tensor, Tensor]:
        """``(jt (c, k, p), jq (c, k, d))``."""
        c, k = self.residual.shape
        p, d = self.widths
        jt = self.residual.new_zeros(c, k, p)
        jq = self.residual.new_zeros(c, k, d)
        for b in self.blocks:
            jt[:, b.rows, b.theta] = b.jt
            jq[:, b.rows, b.q] = b.jq
        return jt, jq

    def normal_terms(self) -> NormalTerms:
        """``JᵀJ`` and ``Jᵀr`` in the arrow's blocks, accumulated body by body."""
        c = self.residual.shape[0]
        p, d = self.widths
        new = self.residual.new_zeros
        u, w, v, g_q, scores = new(c, d * d), new(c, p * d), new(p * p), new(c, d), new(c, p)
        for b in self.blocks:
            r = self.residual[:, b.rows].unsqueeze(1)  # (c, 1, rows)
            flat = b.jt.reshape(-1, b.jt.shape[-1])
            v.index_add_(0, _pairs(b.theta, b.theta, p), (flat.T @ flat).reshape(-1))
            w.index_add_(1, _pairs(b.theta, b.q, d), (b.jt.transpose(1, 2) @ b.jq).flatten(1))
            u.index_add_(1, _pairs(b.q, b.q, d), (b.jq.transpose(1, 2) @ b.jq).flatten(1))
            g_q.index_add_(1, b.q, (r @ b.jq).squeeze(1))
            scores.index_add_(1, b.theta, (r @ b.jt).squeeze(1))
        return NormalTerms(u.view(c, d, d), w.view(c, p, d), v.view(p, p), g_q, scores)

    def apply(self, step_t: Tensor, step_q: Tensor) -> Tensor:
        """``J_θ δθ + J_q δq``: ``(c, k)`` for ``δθ (p,)`` and ``δq (c, d)``."""
        out = torch.zeros_like(self.residual)
        for b in self.blocks:
            moved = b.jt @ step_t[b.theta] + (b.jq @ step_q[:, b.q].unsqueeze(-1)).squeeze(-1)
            out[:, b.rows] += moved
        return out

    def apply_transpose(self, rows: Tensor) -> tuple[Tensor, Tensor]:
        """``(J_θᵀ y (p,), J_qᵀ y (c, d))`` for ``y = rows (c, k)``, per frame for q."""
        c = rows.shape[0]
        p, d = self.widths
        g_t, g_q = rows.new_zeros(p), rows.new_zeros(c, d)
        for b in self.blocks:
            y = rows[:, b.rows]  # (c, r)
            g_t[b.theta] += y.reshape(-1) @ b.jt.reshape(-1, b.jt.shape[-1])
            g_q[:, b.q] += (y.unsqueeze(1) @ b.jq).squeeze(1)
        return g_t, g_q


def _pairs(rows: Tensor, columns: Tensor, width: int) -> Tensor:
    """Flat indices ``rows[i] · width + columns[j]`` of a block, row-major."""
    return (rows.unsqueeze(1) * width + columns.unsqueeze(0)).reshape(-1)
