"""Jacobians by forward-mode AD: the general path, for what has no closed form.

Forward-mode AD keeps process-wide state, and torch imports its compiler stack (about a second)
the first time it runs; the built-in joint types and chains avoid it
(:mod:`kinid.identify.geometry_jacobian`), third-party ones and unusual chains come here.
"""

from __future__ import annotations

import threading

import torch
from torch import Tensor

__all__ = ["forward_jacobian", "FORWARD_AD"]

FORWARD_AD = threading.Lock()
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

    with FORWARD_AD:
        try:
            columns = torch.func.vmap(push, chunk_size=chunk)(tangents)  # (n, m, k)
        except RuntimeError:
            columns = torch.stack([push(t) for t in tangents])
    return columns.movedim(0, -1)
