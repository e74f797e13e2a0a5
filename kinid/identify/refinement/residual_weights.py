"""The refinement's robust weights per (frame, body) pair and its residual degrees of freedom.

:func:`robust_weights` down-weights the (frame, body) pairs whose residual is far above the
typical one and leaves out outliers; :func:`residual_dof` is the residual degrees of freedom a
residual variance is taken over (the unit of a Δχ²).
"""

from __future__ import annotations

import torch
from torch import Tensor

from kinid.identify.batch import Batch

__all__ = ["residual_dof", "robust_weights"]


def robust_weights(
    residual: Tensor, mask: Tensor, huber: float, reject: float = 0.0, per_body: bool = False
) -> Tensor:
    """Robust weight of each (frame, body) pair from its residual norm.

    Pairs above ``huber × median`` get the Huber weight ``huber × median / norm``; pairs above
    ``reject × median`` (when ``reject > 0``) get 0: they are outliers (a swapped marker, a
    flipped cluster), and a pose that wrong carries no information on the geometry. The median
    is over every informative pair, or, with ``per_body``, over each body's own pairs.
    """
    norms = residual.norm(dim=-1)  # (m, n)
    informative = mask & (norms > 1e-6)  # the anchor's pairs are reproduced (to rounding)
    if huber <= 0 or not bool(informative.any()):
        return mask.to(residual.dtype)
    if per_body:
        masked = torch.where(informative, norms, torch.nan)
        median = masked.nanmedian(dim=0).values.nan_to_num(1.0).clamp(min=1e-12)  # (n,)
    else:
        median = norms[informative].median().clamp(min=1e-12)
    threshold = huber * median
    weights = torch.where(norms > threshold, threshold / norms.clamp(min=1e-30), 1.0)
    if reject > 0:
        weights = torch.where(norms > reject * median, 0.0, weights)
    return weights * mask.to(residual.dtype)


def residual_dof(
    chain, batch: Batch, residual: Tensor, n_theta: int, frame_columns: int | None = None
) -> float:
    """Residual degrees of freedom: measured numbers less the free coordinates and parameters.

    6 per informative pose pair, 3 per point pair; ``frame_columns`` free unknowns per frame
    (the model's coordinates when None), of which a coordinate whose reading is in the batch is
    not free.
    """
    informative = batch.mask & (residual.norm(dim=-1) > 1e-6)
    per_pair = torch.full((informative.shape[1],), 6.0, dtype=torch.float64)
    for name in getattr(chain, "points", ()):
        per_pair[chain.bodies.index(name)] = 3.0
    measured = informative.to(torch.float64).cpu() @ per_pair
    if frame_columns is None:
        frame_columns = getattr(chain.model, "n_dof", 0)
    free = float(batch.world.shape[0] * frame_columns)
    if batch.readings is not None and getattr(chain, "readings", None) is not None:
        free -= float((~torch.isnan(batch.readings)).sum())
    return max(float(measured.sum()) - free - n_theta, 1.0)
