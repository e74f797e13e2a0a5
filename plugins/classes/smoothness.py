"""The ``smooth`` regularizer: joint coordinates that change smoothly in time.

The trainer batches the training frames as windows of ``L`` consecutive frames
(``-R window=L``, default 16; :attr:`kinid.identify.learning.regularizer.Regularizer.batching`). In
each
window, with frames ``k`` at times ``t_k`` and encoded coordinates ``q_k``, the steps are
``h_k = t_{k+1} - t_k`` and the finite differences, exact on an uneven time grid, are

- first (``-R order=1``): ``v_k = (q_{k+1} - q_k) / h_k``, the term ``e_k = τ · v_k / s``;
- second (``-R order=2``, the default):
  ``a_k = 2 · ((q_{k+1} - q_k) / h_k - (q_k - q_{k-1}) / h_{k-1}) / (h_k + h_{k-1})``,
  the term ``e_k = τ² · a_k / s``;

and the penalty is ``Σ_windows Σ_k ‖e_k‖² / P``, where:

- ``τ`` is ``-R time_scale`` in seconds (default 0.02): ``τ² a`` is the change of a coordinate
  that its curvature makes over ``τ`` (``τ v`` the change its velocity makes);
- ``s`` is each coordinate's residual scale (:attr:`RegularizerContext.q_scale`: the rotation
  scale ``--rot-scale-deg``, 0.25° by default, for angles; the position scale ``--pos-scale-mm``
  for lengths), so a term of 1 weighs like a residual of one scale unit;
- ``P`` is the number of measured (frame, body) pairs of the batch, the reconstruction's
  denominator, so the loss is ``(Σ residual² + weight · Σ ‖e‖²) / P``: a maximum a posteriori
  fit under a Gaussian prior on the acceleration (velocity) of standard deviation
  ``s / (τ² √weight)`` (``s / (τ √weight)``).

For a smooth motion ``a_k`` tends to ``q''`` as the frame rate grows and both sums grow with the
number of frames alike, so the penalty does not depend on the frame rate. A difference across a
step longer than ``-R max_gap`` seconds (default 0.1; a gap in the recording, frames that were
not usable or were held out for validation) or not positive is left out. The weight is
``--reg-weight`` (default 1).
"""

from __future__ import annotations

import torch
from torch import Tensor

from kinid.identify.learning.encoder import Latent
from kinid.identify.learning.regularizer import Regularizer, RegularizerContext

__all__ = ["SmoothRegularizer"]


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise ValueError("expected a positive number")
    return value


def _order(text: str) -> int:
    value = int(text)
    if value not in (1, 2):
        raise ValueError("expected 1 (velocity) or 2 (acceleration)")
    return value


class SmoothRegularizer(Regularizer):
    """Penalise the finite-difference velocity or acceleration of q over consecutive frames."""

    name = "smooth"
    description = "AE + weight·Σ‖τ²·q''/scale‖² over windows of consecutive frames (smooth angles)"
    default_weight = 1.0
    batching = "windows"
    needs_time = True
    option_spec = {
        "time_scale": (_positive_float, 0.02),
        "order": (_order, 2),
        "max_gap": (_positive_float, 0.1),
    }

    def penalty(self, latent: Latent, context: RegularizerContext) -> Tensor:
        if context.time is None:
            raise ValueError("the smooth regularizer needs the frames' time stamps")
        q = context.windowed(latent.mean)  # (w, L, d)
        if context.q_scale is not None:
            q = q / context.q_scale.to(q)
        time = context.windowed(context.time)  # (w, L), float64
        step = (time[:, 1:] - time[:, :-1]).to(q.dtype)  # (w, L-1)
        valid = (step > 0) & (step <= self.options["max_gap"])
        step = torch.where(valid, step, torch.ones_like(step))
        velocity = (q[:, 1:] - q[:, :-1]) / step[..., None]  # (w, L-1, d)
        tau = self.options["time_scale"]
        if self.options["order"] == 1:
            terms = (tau * velocity).square().sum(-1) * valid
        else:
            span = step[:, 1:] + step[:, :-1]  # (w, L-2)
            accel = 2.0 * (velocity[:, 1:] - velocity[:, :-1]) / span[..., None]
            terms = (tau**2 * accel).square().sum(-1) * (valid[:, 1:] & valid[:, :-1])
        return terms.sum() / context.mask.sum().clamp(min=1)

    def extra_repr(self) -> str:
        options = ", ".join(f"{k}={v}" for k, v in self.options.items())
        return f"weight={self.weight}, {options}"
