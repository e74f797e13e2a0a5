"""The encoder fitted alone to known joint coordinates (supervised regression).

After the refinement every refined frame has its optimal coordinates at the refined geometry; the
encoder only has to learn that map. Regressing the coordinates directly is what the
reconstruction loss does in the end (its minimiser over the encoder, with the geometry frozen, is
each frame's inverse kinematics) but it needs no pass through the decoder and is better
conditioned: on the real hand, 20 epochs of it gave a validation MSE of 5.7e-5 in a third of the
time that 20 epochs of the reconstruction loss took to reach 6.8e-5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from kinid.identify.learning.adam import Adam
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.learning.encoder import Encoder
from kinid.identify.learning.train_state import cosine_factor

__all__ = ["REFIT_EPOCHS", "REFIT_STEPS", "AngleFit", "fit_encoder_to_angles"]

REFIT_EPOCHS = 40
"""Default epochs of the supervised refit after the refinement."""
REFIT_STEPS = 300
"""Adam steps the run's refit takes at most (rounded up to epochs; see
:func:`kinid.identify.learning.train_state.capped_epochs`)."""


@dataclass
class AngleFit:
    """What :func:`fit_encoder_to_angles` did.

    Attributes:
        epochs: Epochs run.
        steps: Adam steps taken (non-finite ones are skipped).
        skipped: Steps skipped for a non-finite loss or gradient.
        loss: Mean squared scaled coordinate error over the last epoch.
    """

    epochs: int = 0
    steps: int = 0
    skipped: int = 0
    loss: float = math.nan

    def as_dict(self) -> dict:
        """JSON-ready copy."""
        return {
            "epochs": self.epochs,
            "steps": self.steps,
            "skipped_steps": self.skipped,
            "loss": self.loss,
        }


def fit_encoder_to_angles(
    encoder: Encoder,
    dataset: PoseDataset,
    frames: np.ndarray,
    targets: Tensor,
    scales: Tensor,
    epochs: int,
    generator: torch.Generator,
    *,
    batch_size: int = 256,
    lr: float = 1e-3,
    final_lr_fraction: float = 0.1,
) -> AngleFit:
    """Train ``encoder`` (only) to output ``targets`` on the poses of ``frames``.

    The loss is the mean of ``((mean - target) / scale)²`` over frames and coordinates (a
    variational encoder's variance is not trained). Adam, with a cosine from ``lr`` down to
    ``lr · final_lr_fraction``; the batch order comes from ``generator``, so a seeded run repeats
    bit for bit.

    Args:
        encoder: The encoder (its parameters are updated in place).
        dataset: The recording's frames.
        frames: ``(m,)`` recording frame numbers.
        targets: ``(m, n_dof)`` coordinates of those frames.
        scales: ``(n_dof,)`` the residual scale of each coordinate
            (:func:`kinid.identify.learning.training.coordinate_scales`).
        epochs: Passes over ``frames``.
        generator: Random generator of the batch order.
        batch_size: Frames per step.
        lr: Starting learning rate (the encoder's own ``lr`` wins when it has one).
        final_lr_fraction: Where the cosine ends, as a fraction of ``lr``.

    Returns:
        What the fit did.
    """
    params = [p for p in encoder.parameters() if p.requires_grad]
    outcome = AngleFit()
    if not params or epochs <= 0 or len(frames) == 0:
        return outcome
    device = targets.device
    base_lr = encoder.lr or lr
    optimizer = Adam(params, lr=base_lr)
    scales = scales.to(targets)
    n_batches = math.ceil(len(frames) / batch_size)
    total = epochs * n_batches
    was_training = encoder.training
    encoder.train()
    for epoch in range(epochs):
        order = torch.randperm(len(frames), generator=generator)
        losses, counted = [], 0
        for first in range(0, len(frames), batch_size):
            rows = order[first : first + batch_size]
            fraction = (epoch * n_batches + first // batch_size) / max(total, 1)
            for group in optimizer.param_groups:
                group["lr"] = base_lr * cosine_factor(fraction, final_lr_fraction)
            batch = dataset.batch(frames[rows.numpy()], device)
            error = (encoder(batch).mean - targets[rows.to(device)]) / scales
            loss = error.square().mean()
            optimizer.zero_grad(set_to_none=True)
            if not bool(torch.isfinite(loss)):
                outcome.skipped += 1
                continue
            loss.backward()
            norm = torch.nn.utils.clip_grad_norm_(params, math.inf)  # the norm only, no clipping
            if not bool(torch.isfinite(norm)):
                outcome.skipped += 1
                continue
            optimizer.step()
            outcome.steps += 1
            losses.append(float(loss.detach()) * len(rows))
            counted += len(rows)
        outcome.epochs = epoch + 1
        if counted:
            outcome.loss = sum(losses) / counted
    encoder.train(was_training)
    return outcome
