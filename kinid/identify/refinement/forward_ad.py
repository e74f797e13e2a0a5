"""Jacobians by forward-mode AD: the general path, for what has no closed form.

Forward-mode AD keeps process-wide state, and torch imports its compiler stack (about a second)
the first time it runs; the built-in joint types and chains avoid it
(:mod:`kinid.identify.refinement.geometry_jacobian`), third-party ones and unusual chains come here.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.metrics import DEFAULT_POS_SCALE, DEFAULT_ROT_SCALE, pose_residual

__all__ = ["forward_jacobian", "autodiff_jacobians", "chain_arguments", "FORWARD_AD"]

FORWARD_AD = threading.Lock()
"""Forward-mode AD keeps process-wide state: runs in threads (``kinid compare`` with a thread
pool) take turns."""


def chain_arguments(q: Tensor, batch: Batch) -> tuple:
    """The chain's arguments for ``batch``: ``(q, anchor)``, and the readings when it has them.

    With time offsets (``batch.reading_rates``) the readings' rates follow the readings.

    A third-party chain that takes no readings is still called as before.
    """
    if batch.readings is None:
        return (q, batch.anchor)
    if batch.reading_rates is None:
        return (q, batch.anchor, batch.readings)
    return (q, batch.anchor, batch.readings, batch.reading_rates)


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


def autodiff_jacobians(
    chain,
    params: Sequence[torch.nn.Parameter],
    theta: Tensor,
    q: Tensor,
    batch: Batch,
    sqrt_weights: Tensor | None = None,
    pos_scale: float = DEFAULT_POS_SCALE,
    rot_scale: float = DEFAULT_ROT_SCALE,
) -> tuple[Tensor, Tensor, Tensor]:
    """The weighted residual and its Jacobians by forward-mode AD through the whole chain.

    What :func:`kinid.identify.refinement.geometry_jacobian.residual_jacobians` gives (the same
    arguments),
    for any chain.
    """
    lookup = {id(p): name for name, p in chain.named_parameters()}
    names = [lookup[id(p)] for p in params]
    shapes = [p.shape for p in params]
    sizes = [p.numel() for p in params]

    def weighted(tt: Tensor, qq: Tensor) -> Tensor:
        values = [v.reshape(s) for v, s in zip(tt.split(sizes), shapes, strict=True)]
        state = dict(zip(names, values, strict=True))
        pred = torch.func.functional_call(chain, state, chain_arguments(qq, batch))
        out = pose_residual(pred, batch.world, batch.mask, pos_scale, rot_scale)
        if sqrt_weights is not None:
            out = out * sqrt_weights
        return out.reshape(qq.shape[0], -1)

    with torch.no_grad():
        residual = weighted(theta, q)
        jq = forward_jacobian(lambda qq: weighted(theta, qq), q)
        if theta.numel():
            jt = forward_jacobian(lambda tt: weighted(tt, q), theta)
        else:  # no geometry (a per-frame solve): forward_jacobian needs a column
            jt = residual.new_zeros(*residual.shape, 0)
    return residual, jt, jq
