"""The built-in regularizers against their formulas, and their gradients."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

import kinid
from kinid.identify.learning.encoder import Latent
from kinid.identify.learning.regularizer import Regularizer, RegularizerContext
from kinid.identify.run import IdentifyConfig, identify
from kinid.plugins.manager import regularizers
from kinid.tools.simulate import simulate

from .conftest import REPO


def _get(name, weight=None):
    return regularizers().get(name)(weight)


def _ctx(mask):
    return RegularizerContext(mask=mask)


def test_ae_is_the_mean_squared_residual_without_penalty():
    reg = _get("ae")
    residual = torch.arange(24, dtype=torch.float64).view(1, 2, 12)
    mask = torch.tensor([[True, True]])
    total, parts = reg.loss(residual, Latent(torch.zeros(1, 3)), _ctx(mask))
    assert math.isclose(float(total), float(residual.square().sum()) / 2)
    assert parts["penalty"] == 0.0


def test_ica_penalty_is_the_off_diagonal_covariance_squared():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q[:, 1] += 0.8 * q[:, 0]
    reg = _get("ica")
    value = float(reg.penalty(Latent(torch.tensor(q)), _ctx(torch.ones(50, 1, dtype=torch.bool))))
    cov = np.cov(q, rowvar=False)
    assert math.isclose(value, float((cov**2).sum() - (np.diag(cov) ** 2).sum()), rel_tol=1e-12)
    independent = np.eye(4)[np.arange(40) % 4] * np.array([1.0, 2.0, 3.0, 4.0])
    centred = float(
        reg.penalty(Latent(torch.tensor(independent)), _ctx(torch.ones(40, 1, dtype=torch.bool)))
    )
    assert centred > 0  # one-hot columns are anti-correlated: the penalty sees it
    assert reg.weight == reg.default_weight > 0


def test_ica_gradient_matches_finite_differences():
    q = torch.randn(12, 3, dtype=torch.float64, requires_grad=True)
    reg = _get("ica")
    context = _ctx(torch.ones(12, 1, dtype=torch.bool))
    assert torch.autograd.gradcheck(lambda x: reg.penalty(Latent(x), context), (q,))


def test_vae_nll_kl_and_reparameterisation():
    reg = _get("vae", weight=0.5)
    assert math.isclose(math.exp(float(reg.log_std.detach())), 0.05)
    residual = torch.randn(6, 2, 12, dtype=torch.float64)
    mask = torch.ones(6, 2, dtype=torch.bool)
    context = _ctx(mask)
    sigma = 0.05
    expected = (residual.square().sum() / (2 * sigma**2) + 6 * 2 * 12 * math.log(sigma)) / 12
    assert math.isclose(
        float(reg.reconstruction(residual, context).detach()), float(expected), rel_tol=1e-12
    )
    mean = torch.randn(6, 3, dtype=torch.float64, requires_grad=True)
    logvar = torch.randn(6, 3, dtype=torch.float64, requires_grad=True)
    latent = Latent(mean, logvar)
    kl = 0.5 * (mean.square() + logvar.exp() - 1 - logvar).sum() / 12
    assert math.isclose(
        float(reg.penalty(latent, context).detach()), float(kl.detach()), rel_tol=1e-12
    )
    torch.manual_seed(0)
    sample = reg.sample(latent)
    sample.sum().backward()
    assert logvar.grad is not None and logvar.grad.abs().sum() > 0  # reparameterised
    assert torch.autograd.gradcheck(
        lambda m, v: reg.penalty(Latent(m, v), context),
        (mean.detach().requires_grad_(), logvar.detach().requires_grad_()),
    )
    assert reg.variational and not _get("ae").variational


@pytest.mark.parametrize("name", sorted(regularizers().names()))
def test_unknown_options_are_refused_with_the_valid_ones(name):
    reg_cls = regularizers().get(name)
    with pytest.raises(kinid.ConfigError, match=f"regularizer '{name}': unknown option 'bogus'"):
        reg_cls(None, bogus="1")
    valid = sorted(reg_cls.options_with_window())
    listed = re.escape("valid options: " + (", ".join(valid) or "(none)"))
    with pytest.raises(kinid.ConfigError, match=listed):
        reg_cls(None, bogus="1")
    reg = reg_cls(None, **{key: str(default) for key, (_, default) in reg_cls.option_spec.items()})
    assert set(reg.options) == set(valid)
    assert (reg.window is None) == (reg_cls.batching == "frames")


def test_an_unknown_batching_is_a_plugin_error():
    class Sideways(Regularizer):
        name = "sideways"
        batching = "diagonal"

    with pytest.raises(
        kinid.PluginError, match="unknown batching 'diagonal'; valid: frames, windows"
    ):
        Sideways()


def test_identify_refuses_an_unknown_reg_option():
    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, _, _ = simulate(model, 60, seed=0)
    config = IdentifyConfig(reg="ica", reg_options={"bogus": "1"}, refine=False)
    with pytest.raises(kinid.ConfigError, match="regularizer 'ica': unknown option 'bogus'"):
        identify(model, recording, config)


def test_a_regularizer_with_the_old_mask_signature_is_a_plugin_error():
    class Old(Regularizer):
        name = "old"

        def penalty(self, latent, mask):
            return mask.sum()

    with pytest.raises(kinid.PluginError, match=r"penalty\(\) takes 'mask'.*context.mask"):
        Old()
