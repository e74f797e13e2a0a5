"""The built-in regularizers against their formulas, and their gradients."""

from __future__ import annotations

import math

import numpy as np
import torch

from kinid.identify.encoder import Latent
from kinid.plugins.manager import regularizers


def _get(name, weight=None):
    return regularizers().get(name)(weight)


def test_ae_is_the_mean_squared_residual_without_penalty():
    reg = _get("ae")
    residual = torch.arange(24, dtype=torch.float64).view(1, 2, 12)
    mask = torch.tensor([[True, True]])
    total, parts = reg.loss(residual, Latent(torch.zeros(1, 3)), mask)
    assert math.isclose(float(total), float(residual.square().sum()) / 2)
    assert parts["penalty"] == 0.0


def test_ica_penalty_is_the_off_diagonal_covariance_squared():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q[:, 1] += 0.8 * q[:, 0]
    reg = _get("ica")
    value = float(reg.penalty(Latent(torch.tensor(q)), torch.ones(50, 1, dtype=torch.bool)))
    cov = np.cov(q, rowvar=False)
    assert math.isclose(value, float((cov**2).sum() - (np.diag(cov) ** 2).sum()), rel_tol=1e-12)
    independent = np.eye(4)[np.arange(40) % 4] * np.array([1.0, 2.0, 3.0, 4.0])
    centred = float(
        reg.penalty(Latent(torch.tensor(independent)), torch.ones(40, 1, dtype=torch.bool))
    )
    assert centred > 0  # one-hot columns are anti-correlated: the penalty sees it
    assert reg.weight == reg.default_weight > 0


def test_ica_gradient_matches_finite_differences():
    q = torch.randn(12, 3, dtype=torch.float64, requires_grad=True)
    reg = _get("ica")
    mask = torch.ones(12, 1, dtype=torch.bool)
    assert torch.autograd.gradcheck(lambda x: reg.penalty(Latent(x), mask), (q,))


def test_vae_nll_kl_and_reparameterisation():
    reg = _get("vae", weight=0.5)
    assert math.isclose(math.exp(float(reg.log_std.detach())), 0.05)
    residual = torch.randn(6, 2, 12, dtype=torch.float64)
    mask = torch.ones(6, 2, dtype=torch.bool)
    sigma = 0.05
    expected = (residual.square().sum() / (2 * sigma**2) + 6 * 2 * 12 * math.log(sigma)) / 12
    assert math.isclose(
        float(reg.reconstruction(residual, mask).detach()), float(expected), rel_tol=1e-12
    )
    mean = torch.randn(6, 3, dtype=torch.float64, requires_grad=True)
    logvar = torch.randn(6, 3, dtype=torch.float64, requires_grad=True)
    latent = Latent(mean, logvar)
    kl = 0.5 * (mean.square() + logvar.exp() - 1 - logvar).sum() / 12
    assert math.isclose(
        float(reg.penalty(latent, mask).detach()), float(kl.detach()), rel_tol=1e-12
    )
    torch.manual_seed(0)
    sample = reg.sample(latent)
    sample.sum().backward()
    assert logvar.grad is not None and logvar.grad.abs().sum() > 0  # reparameterised
    assert torch.autograd.gradcheck(
        lambda m, v: reg.penalty(Latent(m, v), mask),
        (mean.detach().requires_grad_(), logvar.detach().requires_grad_()),
    )
    assert reg.variational and not _get("ae").variational
