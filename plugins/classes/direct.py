"""The ``direct`` encoder: per-frame joint coordinates optimised directly (no network).

A baseline with no approximation error from a network: every training frame owns its own q,
learned with the geometry. Frames outside the training set (validation, export) are solved by
per-frame inverse kinematics on the current geometry
(:func:`kinid.identify.refinement.ik.solve_ik`), starting
from the training frame nearest in time. With a variational regularizer it also learns a per-frame
log-variance. Options: ``ik_iterations`` (default 50).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.learning.encoder import Encoder, EncoderContext, Latent
from kinid.identify.refinement.ik import solve_ik
from kinid.options import parse_options


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise ValueError("expected a positive integer")
    return value


class DirectEncoder(Encoder):
    """Free joint coordinates per training frame."""

    name = "direct"
    description = "per-frame joint coordinates optimised directly; IK for other frames"
    lr = 1e-2

    def __init__(self, context: EncoderContext, **options: str) -> None:
        super().__init__(context)
        self.options = parse_options(
            "encoder 'direct'", options, {"ik_iterations": (_positive_int, 50)}
        )
        start = context.q_center.to(context.dtype).expand(context.n_train, -1).clone()
        self.q = torch.nn.Parameter(start)  # (n_train, n_dof)
        if context.variational:
            self.logvar = torch.nn.Parameter(torch.full_like(start, -6.0))
        self.register_buffer("train_frames", context.train.frames.clone())

    def warm_start(self, chain, batch: Batch) -> bool:
        q = solve_ik(chain, batch, self.q.detach()[batch.index], self.options["ik_iterations"])
        with torch.no_grad():
            self.q[batch.index] = q
        return True

    def reparametrize(self, scale: Tensor, offset: Tensor) -> bool:
        with torch.no_grad():
            self.q.mul_(scale.to(self.q)).add_(offset.to(self.q))
        return True

    def forward(self, batch: Batch) -> Latent:
        index = batch.index
        if bool((index < 0).any()):
            raise ValueError("the direct encoder only knows its training frames; use infer()")
        logvar = self.logvar[index] if self.context.variational else None
        return Latent(mean=self.q[index], logvar=logvar)

    def infer(self, batch: Batch, chain) -> Latent:
        known = batch.index >= 0
        if bool(known.all()):
            return Latent(mean=self.q[batch.index].detach())
        train = self.train_frames.cpu().numpy()
        frames = batch.frames.cpu().numpy()
        nearest = np.clip(np.searchsorted(train, frames), 0, len(train) - 1)
        start = self.q.detach()[torch.as_tensor(nearest, device=self.q.device)]
        start = torch.where(known[:, None], self.q.detach()[batch.index.clamp(min=0)], start)
        q = solve_ik(chain, batch, start, iterations=self.options["ik_iterations"])
        return Latent(mean=torch.where(known[:, None], start, q))
