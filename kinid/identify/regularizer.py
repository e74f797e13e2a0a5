"""The regularizer abstraction: how a latent is decoded and what the training loss adds.

A regularizer is a :class:`torch.nn.Module` subclass of :class:`Regularizer`, registered by a
plugin through ``register_regularizers`` and chosen with ``--reg``. The training step is

1. ``latent = encoder(batch)``
2. ``q = regularizer.sample(latent)`` (training only; evaluation decodes ``latent.mean``)
3. ``residual = pose_residual(chain(q), measured)``: ``(b, n, 12)``, scaled, zero where missing
4. ``loss = regularizer.reconstruction(residual, mask) + weight · regularizer.penalty(latent)``

The regularizer may own learnable parameters (the VAE's log standard deviation); they are
trained with the encoder.
"""

from __future__ import annotations

from typing import ClassVar

import torch
from torch import Tensor

from kinid.identify.encoder import Latent

__all__ = ["Regularizer", "mean_squared_residual"]


def mean_squared_residual(residual: Tensor, mask: Tensor) -> Tensor:
    """Mean over measured (frame, body) pairs of the squared residual norm."""
    pairs = mask.sum().clamp(min=1)
    return residual.square().sum() / pairs


class Regularizer(torch.nn.Module):
    """Base class of regularizers; this base is the plain autoencoder (no penalty).

    Args:
        weight: Weight of :meth:`penalty`; :attr:`default_weight` when None.
        **options: Subclass options as strings (unknown ones must raise
            :class:`kinid.ConfigError`).
    """

    name: ClassVar[str]
    """Registry key, the value of ``--reg``."""
    description: ClassVar[str] = ""
    """One line shown by ``kinid plugins``."""
    default_weight: ClassVar[float] = 0.0
    """Weight used when ``--reg-weight`` is not given."""
    variational: ClassVar[bool] = False
    """True when the encoder must output a log-variance."""

    def __init__(self, weight: float | None = None, **options: str) -> None:
        super().__init__()
        self.weight = self.default_weight if weight is None else float(weight)

    def sample(self, latent: Latent) -> Tensor:
        """Joint coordinates decoded during training (default: the mean)."""
        return latent.mean

    def reconstruction(self, residual: Tensor, mask: Tensor) -> Tensor:
        """Reconstruction loss of a ``(b, n, 12)`` residual (default: mean squared norm)."""
        return mean_squared_residual(residual, mask)

    def penalty(self, latent: Latent, mask: Tensor) -> Tensor:
        """The regularization term, before weighting (default: zero)."""
        return latent.mean.new_zeros(())

    def loss(self, residual: Tensor, latent: Latent, mask: Tensor) -> tuple[Tensor, dict]:
        """Total training loss and its parts (``reconstruction``, ``penalty``) as floats."""
        recon = self.reconstruction(residual, mask)
        penalty = self.penalty(latent, mask)
        total = recon + self.weight * penalty if self.weight else recon
        return total, {"reconstruction": float(recon.detach()), "penalty": float(penalty.detach())}
