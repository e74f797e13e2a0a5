"""The built-in regularizers: ``ae`` (none), ``ica`` (decorrelated angles) and ``vae``.

- ``ae``: the plain autoencoder; the loss is the mean squared scaled pose residual.
- ``ica``: adds ``Σ_{i≠j} cov(q_i, q_j)²`` of the batch's joint coordinates (centred covariance),
  pushing the encoder towards independent joint motions.
- ``vae``: the encoder outputs a mean and log-variance per coordinate; a reparameterised sample is
  decoded; the loss is the Gaussian negative log-likelihood of the residual under a learnable
  log standard deviation (initialised to ``log(0.05)``), plus ``weight · KL(N(μ, σ²) ‖ N(0, 1))``
  per frame (weight 1 is the plain evidence lower bound). Evaluation decodes the mean.

None of them takes options (``-R``); the temporal ``smooth`` regularizer is in
:mod:`kinid_plugins.smoothness`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from kinid.identify.learning.encoder import Latent
from kinid.identify.learning.regularizer import Regularizer, RegularizerContext


class AERegularizer(Regularizer):
    """No regularization: the reference's AE."""

    name = "ae"
    description = "plain autoencoder (no regularization)"


class ICARegularizer(Regularizer):
    """Penalise the squared off-diagonal covariance of the encoded coordinates."""

    name = "ica"
    description = "AE + Σ_{i≠j} cov(q_i, q_j)² of the encoded angles"
    default_weight = 10.0

    def penalty(self, latent: Latent, context: RegularizerContext) -> Tensor:
        q = latent.mean
        if q.shape[0] < 2 or q.shape[1] < 2:
            return q.new_zeros(())
        centred = q - q.mean(0, keepdim=True)
        cov = centred.T @ centred / (q.shape[0] - 1)
        off = cov - torch.diag_embed(cov.diagonal())
        return off.square().sum()


class VAERegularizer(Regularizer):
    """Variational autoencoder: Gaussian likelihood with a learnable noise level, KL prior."""

    name = "vae"
    description = "VAE: Gaussian NLL with learnable log-std (init log 0.05) + weight·KL to N(0,1)"
    default_weight = 1.0
    variational = True

    def __init__(self, weight: float | None = None, **options: str) -> None:
        super().__init__(weight, **options)
        self.log_std = torch.nn.Parameter(torch.tensor(math.log(0.05), dtype=torch.float64))

    def sample(self, latent: Latent) -> Tensor:
        assert latent.logvar is not None, "the vae regularizer needs a variational encoder"
        noise = torch.randn_like(latent.mean)
        return latent.mean + noise * torch.exp(0.5 * latent.logvar)

    def reconstruction(self, residual: Tensor, context: RegularizerContext) -> Tensor:
        pairs = context.mask.sum().clamp(min=1)
        entries = residual.shape[-1] * pairs
        log_std = self.log_std.to(residual.dtype)
        squared = residual.square().sum() / torch.exp(2.0 * log_std)
        return (0.5 * squared + entries * log_std) / pairs

    def penalty(self, latent: Latent, context: RegularizerContext) -> Tensor:
        assert latent.logvar is not None
        mask, mean, logvar = context.mask, latent.mean, latent.logvar
        kl = 0.5 * (mean.square() + logvar.exp() - 1.0 - logvar).sum(-1)  # per frame
        # on the reconstruction's footing (per measured pair): weight 1 is the plain ELBO
        return (kl * mask.any(-1)).sum() / mask.sum().clamp(min=1)

    def extra_repr(self) -> str:
        return f"weight={self.weight}, std={math.exp(float(self.log_std.detach())):.3g}"
