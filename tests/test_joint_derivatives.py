"""Closed-form derivatives of the built-in joints' linear terms (``linear_terms_derivatives``).

Checked against central finite differences of ``linear_terms`` and against the forward-mode AD
path the refinement takes for joints without them; and a refinement over hinges runs without
torch's forward-mode machinery (whose first use imports torch's compiler stack, ~1 s).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from kinid.model.spec import JointSpec
from kinid.plugins.manager import joint_types

REPO = Path(__file__).resolve().parents[1]
H = 1e-6


def _joint(type_name: str, rng: np.random.Generator):
    axis = rng.normal(size=3)
    spec = JointSpec(name="j", type=type_name, axis=axis, pos=rng.normal(scale=0.1, size=3))
    joint = joint_types().get(type_name)(spec)
    with torch.no_grad():  # a raw axis off the unit sphere: the normalisation's derivative counts
        joint.axis_raw.mul_(float(rng.uniform(0.5, 2.0)))
    joint.ref = float(rng.normal(scale=0.3))
    return joint


def _numeric(joint, q, name):
    """Central differences of (coeffs, basis, base) by ``name``'s entries, and coeffs by q."""
    param = dict(joint.named_parameters())[name]
    by_param = []
    for i in range(param.numel()):
        parts = []
        for sign in (1.0, -1.0):
            with torch.no_grad():
                param.view(-1)[i] += sign * H
                parts.append(joint.linear_terms(q))
                param.view(-1)[i] -= sign * H
        by_param.append([(a - b) / (2 * H) for a, b in zip(*parts, strict=True)])
    plus = joint.linear_terms(q + H)[0]
    minus = joint.linear_terms(q - H)[0]
    return by_param, (plus - minus) / (2 * H)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), type_name=st.sampled_from(["revolute", "prismatic"]))
def test_closed_forms_match_finite_differences(seed, type_name):
    rng = np.random.default_rng(seed)
    joint = _joint(type_name, rng).double()
    q = torch.tensor(rng.uniform(-2.0, 2.0, size=(5, 1)))
    closed = joint.linear_terms_derivatives(q)
    for got, want in zip(
        (closed.coeffs, closed.basis, closed.base), joint.linear_terms(q), strict=True
    ):
        assert torch.equal(got, want)
    assert set(closed.by_parameter) == {name for name, _ in joint.named_parameters()}
    for name, (d_basis, d_base) in closed.by_parameter.items():
        by_param, by_q = _numeric(joint, q, name)
        for i, (d_coeffs_i, d_basis_i, d_base_i) in enumerate(by_param):
            assert float(d_coeffs_i.abs().max()) < 1e-7  # the coefficients read q only
            torch.testing.assert_close(d_basis[i], d_basis_i, atol=1e-7, rtol=0)
            torch.testing.assert_close(d_base[i], d_base_i, atol=1e-7, rtol=0)
        torch.testing.assert_close(closed.coeffs_by_q[:, :, 0], by_q, atol=1e-7, rtol=0)


@pytest.mark.parametrize("type_name", ["revolute", "prismatic"])
def test_closed_forms_equal_the_forward_mode_path(type_name, monkeypatch):
    from kinid.identify.chain import TrackedChain
    from kinid.identify.refinement.local_jacobians import chain_factors, joint_jacobian
    from kinid.model.kinematic_model import KinematicModel
    from kinid.model.spec import FrameSpec, ModelSpec

    rng = np.random.default_rng(4)
    spec = ModelSpec(
        name="m",
        frames=[
            FrameSpec(name="base", parent=None),
            FrameSpec(
                name="link",
                parent="base",
                pos=np.array([0.1, 0.0, 0.2]),
                joints=[
                    JointSpec(
                        name="j", type=type_name, axis=rng.normal(size=3), pos=rng.normal(size=3)
                    )
                ],
            ),
        ],
    )
    chain = TrackedChain(KinematicModel(spec), ["base", "link"])
    params = [p for p in chain.model.joint("j").parameters()]
    plan = chain_factors(chain, params)
    factor = next(f for f in plan.factors if f.motion is not None)
    theta = torch.cat([p.detach().reshape(-1) for p in params]) * 1.3
    q = torch.tensor(rng.uniform(-2.0, 2.0, size=(7, 1)))
    closed_value, closed_jac = joint_jacobian(factor, theta, q)
    monkeypatch.setattr(type(factor.module), "linear_terms_derivatives", lambda self, q: None)
    ad_value, ad_jac = joint_jacobian(factor, theta, q)
    torch.testing.assert_close(closed_value, ad_value, atol=1e-14, rtol=0)
    torch.testing.assert_close(closed_jac, ad_jac, atol=1e-13, rtol=0)


def test_a_refinement_over_hinges_runs_without_forward_mode_ad(tmp_path):
    script = f"""
import sys
import kinid
from kinid.cli.main import cli
model = "{REPO / "models" / "knee_1dof.urdf"}"
cli(["simulate", "--robot", model, "--out", "{tmp_path / "sim"}", "--frames", "300"],
    standalone_mode=False)
cli(["identify", "--robot", model, "--data", "{tmp_path / "sim" / "data.npz"}", "--out",
     "{tmp_path / "run"}", "--epochs", "2", "-q"], standalone_mode=False)
print("loaded" if "torch._dynamo" in sys.modules else "not loaded")
"""
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "not loaded"
    assert (tmp_path / "run" / "report.json").exists()
