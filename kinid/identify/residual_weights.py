"""The refinement's robust weights per (frame, body) pair and its residual degrees of freedom.

:func:`robust_weights` down-weights the (frame, body) pairs whose residual is far above the
typical one and leaves out outliers; :func:`residual_dof` is the residual degrees of freedom a
residual variance is taken over (the unit of a Δχ²).
"""

from __future__ import annotations

import torch
from torch import Tensor

from kinid.identify.batch import Batch

__all__ = ["frame_redundancy", "residual_dof", "robust_weights"]


def robust_weights(
    residual: Tensor,
    mask: Tensor,
    huber: float,
    reject: float = 0.0,
    per_body: bool = False,
    judged: Tensor | None = None,
) -> Tensor:
    """Robust weight of each (frame, body) pair from its residual norm.

    Pairs above ``huber × median`` get the Huber weight ``huber × median / norm``; pairs above
    ``reject × median`` (when ``reject > 0``) get 0: they are outliers (a swapped marker, a
    flipped cluster), and a pose that wrong carries no information on the geometry. The median
    is over every informative pair, or, with ``per_body``, over each body's own pairs. Only the
    frames ``judged`` (``(m,)`` bool, all when None) are weighed: the others keep weight 1 and
    stay out of the median (:func:`frame_redundancy`).
    """
    norms = residual.norm(dim=-1)  # (m, n)
    informative = mask & (norms > 1e-6)  # the anchor's pairs are reproduced (to rounding)
    if judged is not None:
        informative = informative & judged.unsqueeze(-1)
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
    if judged is not None:
        weights = torch.where(judged.unsqueeze(-1), weights, 1.0)
    return weights * mask.to(residual.dtype)


def frame_redundancy(chain, batch: Batch) -> Tensor:
    """``(m,)`` numbers each frame measures beyond its own free coordinates.

    6 per measured pose pair and 3 per point pair (the anchor's left out: predictions are made
    relative to it), less the coordinates the frame does not read. A frame at 0 or below is
    fitted exactly by its own angles whatever the geometry (a 6-DOF arm tracked at base and
    flange), so its residual cannot tell a wrong pose: only rounding and an unfinished solve
    are left in it, and judging those against their median would list frames as outliers.
    """
    n = batch.mask.shape[1]
    per_pair = torch.full((n,), 6.0, dtype=torch.float64)
    for name in getattr(chain, "points", ()):
        per_pair[chain.bodies.index(name)] = 3.0
    if getattr(chain, "anchor", None) is not None:
        per_pair[chain.anchor] = 0.0
    measured = batch.mask.to(torch.float64).cpu() @ per_pair
    free = torch.full_like(measured, float(getattr(chain.model, "n_dof", 0)))
    if batch.readings is not None and getattr(chain, "readings", None) is not None:
        free -= (~torch.isnan(batch.readings)).sum(dim=1).to(torch.float64).cpu()
    return (measured - free).to(batch.mask.device)


def residual_dof(chain, batch: Batch, residual: Tensor, n_theta: int) -> float:
    """Residual degrees of freedom: measured numbers less the free coordinates and parameters.

    6 per informative pose pair, 3 per point pair; a coordinate whose reading is in the batch is
    not free.
    """
    informative = batch.mask & (residual.norm(dim=-1) > 1e-6)
    per_pair = torch.full((informative.shape[1],), 6.0, dtype=torch.float64)
    for name in getattr(chain, "points", ()):
        per_pair[chain.bodies.index(name)] = 3.0
    measured = informative.to(torch.float64).cpu() @ per_pair
    free = float(batch.world.shape[0] * getattr(chain.model, "n_dof", 0))
    if batch.readings is not None and getattr(chain, "readings", None) is not None:
        free -= float((~torch.isnan(batch.readings)).sum())
    return max(float(measured.sum()) - free - n_theta, 1.0)
