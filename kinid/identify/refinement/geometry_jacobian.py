"""Jacobians of the refinement's weighted pose residual, propagated along the chain's tree.

The Levenberg-Marquardt refinement (:mod:`kinid.identify.refinement.refine`) needs, per chunk of
frames,
the Jacobians of the weighted, flattened pose residual by the geometry θ and by each frame's
coordinates q. Pushing one tangent per column through the whole forward kinematics
(:func:`kinid.identify.refinement.forward_ad.forward_jacobian`) repeats the same products for every
column. Here each column enters one local transform ``L`` of the product
(:mod:`kinid.identify.refinement.local_jacobians`), whose derivative ``dL`` comes from ``L`` alone
(a closed form for the built-in joints and the fixed transforms, forward-mode AD on one
joint for third-party ones), and the pose of every tracked body ``b`` below it moves by

    ``dP_b = W_before · dL · W_after⁻¹ · P_b = H · P_b``,

with ``W_before`` and ``W_after`` the model-world poses before and after ``L``. An anchored
chain predicts ``B · P_b`` with ``B = A · P_a⁻¹`` (``A`` the anchor's measured pose), so its
derivative is ``B · (H·[b below L] - H·[a below L]) · P_b``; a registered chain has the
registration as the first local transform. ``H`` is one ``(3, 4)`` matrix per frame and
column, and the residual's rows, linear in the predicted pose, follow per body from one batched
product with a ``(12, 12)`` matrix built from ``P_b``, the residual scales and the weights, over
the columns of the local transforms above that body only (the others are zero).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.metrics import DEFAULT_POS_SCALE, DEFAULT_ROT_SCALE, pose_residual
from kinid.identify.refinement.forward_ad import autodiff_jacobians
from kinid.identify.refinement.jacobian_blocks import BodyBlock, ChunkJacobian
from kinid.identify.refinement.local_jacobians import (
    ChainFactors,
    UnsupportedChain,
    chain_factors,
    joint_jacobian,
    rigid_jacobians,
)
from kinid.model import kernel

__all__ = [
    "residual_jacobians",
    "residual_jacobian_chunks",
    "residual_jacobian_blocks",
    "entries_per_frame",
    "autodiff_jacobians",
]

_ROWS = [0, 1, 2] + [r for r in range(3) for _ in range(3)]
_COLS = [3, 3, 3] + [s for _ in range(3) for s in range(3)]
"""Row and column of the pose matrix behind each of a body's 12 residual entries."""


def _compose(a: Tensor, b: Tensor) -> Tensor:
    """``a · b`` of affine ``(..., 3, 4)`` matrices, batch dimensions broadcast."""
    out = a[..., :3] @ b
    return torch.cat([out[..., :3], out[..., 3:] + a[..., 3:]], dim=-1)


def _weights(batch: Batch, sqrt_weights: Tensor | None, dtype: torch.dtype) -> Tensor:
    """``(c, n)`` factor of each (frame, body) pair's residual: its mask times ``√w``."""
    weights = batch.mask.to(dtype)
    if sqrt_weights is not None:
        weights = weights * sqrt_weights.reshape(weights.shape)
    return weights


def _row_maps(poses: Tensor, weights: Tensor, pos_scale: float, rot_scale: float) -> Tensor:
    """``(c, n, 12, 12)``: per body, maps ``H`` (row-major ``(3, 4)``) to the rows of ``H · P_b``.

    Row ``i`` of body ``b`` holds ``scale_i · w_b · P̃_b[:, s_i]`` in the block of ``H``'s row
    ``r_i``, with ``P̃`` the ``(4, 4)`` pose and ``(r_i, s_i)`` the pose entry of residual entry
    ``i``.
    """
    c, n = poses.shape[:2]
    homogeneous = torch.zeros(c, n, 4, 4, dtype=poses.dtype, device=poses.device)
    homogeneous[:, :, :3] = poses
    homogeneous[:, :, 3, 3] = 1.0
    scale = torch.tensor(
        [1.0 / pos_scale] * 3 + [1.0 / (math.sqrt(2.0) * rot_scale)] * 9,
        dtype=poses.dtype,
        device=poses.device,
    )
    pick = torch.zeros(12, 3, 4, dtype=poses.dtype, device=poses.device)
    pick[torch.arange(12), _ROWS, _COLS] = 1.0
    weighted = homogeneous * weights[:, :, None, None]
    out = torch.einsum("irs,cbus->cbiru", pick, weighted) * scale[:, None, None]
    return out.reshape(c, n, 12, 12)


def _signs(plan: ChainFactors) -> list[list[tuple[int, float]]]:
    """Per factor, ``(body, ±1)`` for each tracked body its columns move (see the module)."""
    out = []
    for factor in plan.factors:
        sign = dict.fromkeys(factor.bodies, 1.0)
        if plan.anchor is not None and plan.anchor in factor.bodies:
            # the anchor moves with it: B = A · P_a⁻¹ moves too
            sign = {b: s - 1.0 for b, s in sign.items()}
            sign |= {b: -1.0 for b in range(len(plan.ends)) if b not in factor.bodies}
        out.append([(b, s) for b, s in sorted(sign.items()) if s != 0.0])
    return out


def _blocks(
    rows: Tensor, h: Tensor, entries: list[list[tuple[int, int, float]]], widths: tuple[int, int]
) -> list[BodyBlock]:
    """Per body, ``±rows_b · H_j`` over the columns that move it (:class:`BodyBlock`).

    Per body, the columns that move it are gathered and multiplied in one batched product; a
    column reached twice (a mimic joint below its leader) sums.

    Args:
        rows: ``(c, n, 12, 12)`` row maps (:func:`_row_maps`).
        h: ``(c, N, 12)`` every local column's ``H``.
        entries: Per body, ``(j, target, sign)``: column ``j`` of ``h`` moves the body's pose
            and adds, times ``sign``, to column ``target`` of the Jacobians (θ's ``p``
            columns, then q's ``d``).
        widths: ``(p, d)``.
    """
    p = widths[0]
    device = h.device
    out = []
    for body, items in enumerate(entries):
        if not items:
            continue
        pick, target, sign = (list(column) for column in zip(*items, strict=True))
        chosen = h[:, torch.tensor(pick, device=device)]  # (c, k, 12)
        if any(value != 1.0 for value in sign):
            chosen = chosen * torch.tensor(sign, dtype=h.dtype, device=device)[:, None]
        block = torch.bmm(rows[:, body], chosen.transpose(1, 2))  # (c, 12, k)
        columns = sorted(set(target))  # θ's columns first, then q's
        if len(columns) < len(target):  # a column reached twice: sum its parts
            where = torch.tensor([columns.index(t) for t in target], device=device)
            block = block.new_zeros(*block.shape[:2], len(columns)).index_add_(2, where, block)
        else:
            block = block[..., torch.tensor([target.index(t) for t in columns], device=device)]
        split = sum(column < p for column in columns)
        out.append(
            BodyBlock(
                slice(12 * body, 12 * body + 12),
                torch.tensor(columns[:split], dtype=torch.long, device=device),
                torch.tensor([column - p for column in columns[split:]], device=device),
                block[..., :split],
                block[..., split:],
            )
        )
    return out


def _products(lefts: list[Tensor], jacs: list[Tensor], rights: list[Tensor], width: int) -> Tensor:
    """``(c, F · width, 12)``: ``left_f · dL · right_f`` of each factor's columns, row-major.

    Each factor's columns (``width`` each, zero-padded) are multiplied by its ``left``'s
    rotation, then by its ``right`` as a ``(4, 4)`` matrix (``dL`` has no last row).
    """
    c, count = lefts[0].shape[0], len(jacs)
    local = lefts[0].new_zeros(c, count, 3, width, 4)  # the columns side by side, per row
    for position, jac in enumerate(jacs):
        local[:, position, :, : jac.shape[1]] = jac.transpose(1, 2)
    left = torch.stack(lefts, dim=1)[..., :3].reshape(-1, 3, 3)  # (c F, 3, 3)
    middle = torch.bmm(left, local.view(-1, 3, width * 4))  # (c F, 3, width · 4)
    right = lefts[0].new_zeros(c, count, 4, 4)
    right[:, :, :3] = torch.stack(rights, dim=1)
    right[:, :, 3, 3] = 1.0
    out = torch.bmm(middle.view(-1, 3 * width, 4), right.view(-1, 4, 4))  # (c F, 3 width, 4)
    return out.view(c, count, 3, width, 4).transpose(2, 3).reshape(c, -1, 12)


@dataclass
class _Locals:
    """Every factor's value, local derivatives and model-world poses, for all the frames."""

    plan: ChainFactors
    """The chain's local transforms."""
    signs: list[list[tuple[int, float]]]
    """Per factor, the bodies its columns move and how (:func:`_signs`)."""
    jacs: list[Tensor | None]
    """Per factor, ``(m, k, 3, 4)`` derivatives of its value, or None."""
    before: list[Tensor | None]
    """Per factor, the ``(m, 3, 4)`` model-world pose before it (None: the identity)."""
    after: list[Tensor]
    """Per factor, the ``(m, 3, 4)`` model-world pose after it."""
    n_dof: int
    """Columns of q."""


def _locals(plan: ChainFactors, theta: Tensor, q: Tensor) -> _Locals:
    """The local derivatives and the poses along the tree (``m`` is 1 where constant)."""
    signs = _signs(plan)
    fixed = [k for k, f in enumerate(plan.factors) if f.motion is None]
    rigid = rigid_jacobians([plan.factors[k] for k in fixed], theta)
    local = dict(zip(fixed, rigid, strict=True))
    before: list[Tensor | None] = []
    after: list[Tensor] = []
    for k, (factor, sign) in enumerate(zip(plan.factors, signs, strict=True)):
        if k not in local:
            local[k] = joint_jacobian(factor, theta, q, derivatives=bool(sign))
        previous = after[factor.parent] if factor.parent >= 0 else None
        before.append(previous)
        after.append(local[k][0] if previous is None else _compose(previous, local[k][0]))
    jacs = [local[k][1] for k in range(len(plan.factors))]
    return _Locals(plan, signs, jacs, before, after, q.shape[1])


def _frames(t: Tensor | None, frames: slice) -> Tensor | None:
    """The ``frames`` of a per-frame tensor (a constant one, ``m = 1``, as it is)."""
    return t if t is None or t.shape[0] == 1 else t[frames]


def _chunk(
    locals_: _Locals,
    frames: slice,
    n_theta: int,
    batch: Batch,
    sqrt_weights: Tensor | None,
    scales: tuple[float, float],
) -> ChunkJacobian:
    """:func:`residual_jacobians` of ``frames`` (``batch`` and ``sqrt_weights``: just those)."""
    plan = locals_.plan
    c, n_bodies = len(batch), len(plan.ends)
    after = [_frames(t, frames) for t in locals_.after]
    poses = torch.stack([after[e].expand(c, 3, 4) for e in plan.ends], dim=1)  # (c, n, 3, 4)
    base = None
    if plan.anchor is not None:
        if batch.anchor is None:
            raise ValueError("an anchored chain needs the anchor's measured pose")
        base = _compose(batch.anchor, kernel.invert(poses[:, plan.anchor]))  # (c, 3, 4)
    pred = poses if base is None else _compose(base.unsqueeze(1), poses)
    # every local column's H = B · W_before · dL · W_after⁻¹, all factors at once
    eye = torch.eye(3, 4, dtype=poses.dtype, device=poses.device)
    lefts, rights, jacs = [], [], []
    moved: list[tuple[list[int], list[tuple[int, float]]]] = []
    for k, (factor, sign) in enumerate(zip(plan.factors, locals_.signs, strict=True)):
        jac = _frames(locals_.jacs[k], frames)
        if jac is None or not sign:
            continue  # no column, or moves every body alike (an anchored chain's gauge)
        prior = _frames(locals_.before[k], frames)
        left = prior if base is None else (base if prior is None else _compose(base, prior))
        lefts.append((eye if left is None else left).expand(c, 3, 4))
        rights.append(kernel.invert(after[k]).expand(c, 3, 4))
        jacs.append(jac.expand(c, -1, 3, 4))
        moved.append(([*factor.theta_columns, *(n_theta + j for j in factor.q_columns)], sign))
    width = max([j.shape[1] for j in jacs] + [1])
    entries: list[list[tuple[int, int, float]]] = [[] for _ in range(n_bodies)]
    for position, (columns, sign) in enumerate(moved):
        for offset, column in enumerate(columns):
            for body, value in sign:
                entries[body].append((position * width + offset, column, value))
    h = _products(lefts, jacs, rights, width) if jacs else poses.new_zeros(c, 0, 12)
    pos_scale, rot_scale = scales
    residual = pose_residual(pred, batch.world, batch.mask, pos_scale, rot_scale)
    if sqrt_weights is not None:
        residual = residual * sqrt_weights
    rows = _row_maps(poses, _weights(batch, sqrt_weights, poses.dtype), pos_scale, rot_scale)
    widths = (n_theta, locals_.n_dof)
    return ChunkJacobian(residual.reshape(c, -1), _blocks(rows, h, entries, widths), widths)


def residual_jacobians(
    chain,
    params: Sequence[torch.nn.Parameter],
    theta: Tensor,
    q: Tensor,
    batch: Batch,
    sqrt_weights: Tensor | None = None,
    pos_scale: float = DEFAULT_POS_SCALE,
    rot_scale: float = DEFAULT_ROT_SCALE,
) -> tuple[Tensor, Tensor, Tensor]:
    """The weighted pose residual of ``batch``'s frames and its Jacobians by θ and by q.

    The residual is the refinement's: ``pose_residual(chain(q, batch.anchor), batch.world,
    batch.mask, pos_scale, rot_scale) · sqrt_weights``, flattened per frame, with the
    parameters ``params`` set to ``theta`` (the chain's other parameters keep their values; the
    chain itself is not changed). A chain whose structure is not the plain tracked chain falls
    back to forward-mode AD through the whole chain (:func:`autodiff_jacobians`).

    Args:
        chain: The :class:`kinid.identify.chain.TrackedChain`.
        params: The geometry parameters (members of ``chain``), in θ's order.
        theta: ``(p,)`` their values, flattened and concatenated.
        q: ``(c, n_dof)`` joint coordinates of the frames.
        batch: The ``c`` frames.
        sqrt_weights: ``(c, n_bodies, 1)`` square roots of the pairs' weights, or None (1).
        pos_scale: Position residual scale (metres).
        rot_scale: Rotation residual scale (radians).

    Returns:
        ``(residual (c, k), jt (c, k, p), jq (c, k, n_dof))``, ``k = 12 · n_bodies``.
    """
    whole = [slice(0, q.shape[0])]
    chunks = residual_jacobian_chunks(
        chain, params, theta, q, batch, whole, sqrt_weights, pos_scale, rot_scale
    )
    return next(iter(chunks))


def entries_per_frame(chain, params: Sequence[torch.nn.Parameter], n_dof: int) -> int:
    """Jacobian entries one frame holds in :func:`residual_jacobian_blocks`' body blocks.

    Each tracked body's 12 rows over the θ and q columns that move it (``12 · bodies · (p + d)``
    when the chain falls back to dense forward-mode AD).
    """
    n_theta = sum(p.numel() for p in params)
    try:
        plan = chain_factors(chain, params)
    except UnsupportedChain:
        return 12 * len(chain.bodies) * (n_theta + n_dof)
    columns: list[set[int]] = [set() for _ in plan.ends]
    for factor, sign in zip(plan.factors, _signs(plan), strict=True):
        moved = {*factor.theta_columns, *(n_theta + j for j in factor.q_columns)}
        for body, _ in sign:
            columns[body] |= moved
    return 12 * sum(len(c) for c in columns)


def residual_jacobian_blocks(
    chain,
    params: Sequence[torch.nn.Parameter],
    theta: Tensor,
    q: Tensor,
    batch: Batch,
    pieces: Sequence[slice],
    sqrt_weights: Tensor | None = None,
    pos_scale: float = DEFAULT_POS_SCALE,
    rot_scale: float = DEFAULT_ROT_SCALE,
) -> Iterator[ChunkJacobian]:
    """:func:`residual_jacobians` of each slice of frames in ``pieces``, in turn, as blocks.

    The joints' local derivatives and the poses along the tree are computed once for all the
    frames (small: ``(m, k, 3, 4)`` per joint); only the Jacobians themselves, the large part,
    are made one chunk at a time, so memory stays bounded as with one call per chunk.

    Args:
        chain: As :func:`residual_jacobians`.
        params: As :func:`residual_jacobians`.
        theta: As :func:`residual_jacobians`.
        q: ``(m, n_dof)`` joint coordinates of all the frames.
        batch: All ``m`` frames.
        pieces: Slices of the frames.
        sqrt_weights: ``(m, n_bodies, 1)`` or None.
        pos_scale: As :func:`residual_jacobians`.
        rot_scale: As :func:`residual_jacobians`.

    Yields:
        Each slice's :class:`~kinid.identify.refinement.jacobian_blocks.ChunkJacobian` (one block
        per
        tracked body over the columns that move it; one dense block where the chain falls back
        to forward-mode AD).
    """
    q = q.to(theta.dtype)
    try:
        plan = chain_factors(chain, params)
    except UnsupportedChain:
        for rows in pieces:
            weights = None if sqrt_weights is None else sqrt_weights[rows]
            yield ChunkJacobian.from_dense(
                *autodiff_jacobians(
                    chain, params, theta, q[rows], batch[rows], weights, pos_scale, rot_scale
                )
            )
        return
    with torch.no_grad():
        locals_ = _locals(plan, theta, q)
    for rows in pieces:
        weights = None if sqrt_weights is None else sqrt_weights[rows]
        with torch.no_grad():  # not around the yield: the caller's grad mode stays its own
            out = _chunk(locals_, rows, theta.numel(), batch[rows], weights, (pos_scale, rot_scale))
        yield out


def residual_jacobian_chunks(
    chain,
    params: Sequence[torch.nn.Parameter],
    theta: Tensor,
    q: Tensor,
    batch: Batch,
    pieces: Sequence[slice],
    sqrt_weights: Tensor | None = None,
    pos_scale: float = DEFAULT_POS_SCALE,
    rot_scale: float = DEFAULT_ROT_SCALE,
) -> Iterator[tuple[Tensor, Tensor, Tensor]]:
    """:func:`residual_jacobian_blocks` as dense ``(residual, jt, jq)`` per slice."""
    for chunk in residual_jacobian_blocks(
        chain, params, theta, q, batch, pieces, sqrt_weights, pos_scale, rot_scale
    ):
        yield (chunk.residual, *chunk.dense())
