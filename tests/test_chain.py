"""The decoder: trackers, anchoring, registration, exact predictions at the true geometry."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import kinid
from kinid.identify.chain import REGISTRATION, TrackedChain
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.metrics import pose_residual
from kinid.tools.simulate import simulate

from .conftest import REPO


def _hand():
    return kinid.load_robot(REPO / "models" / "hand.xml")


def test_root_tracked_body_anchors_and_its_offset_is_frozen():
    model = _hand()
    chain = TrackedChain(model, ["ZF_PIP2", "ZF_MCP", "ZF_DIP"])
    assert chain.anchor_name == "ZF_MCP" and chain.registration is None
    anchor = model.frame_transforms[model.frame_names.index("ZF_MCP__tracker")]
    assert not any(p.requires_grad for p in anchor.parameters())
    params = chain.geometry_parameters(["tracker_offsets"])
    assert len(params) == 4  # two free trackers × (quat, pos)


def test_no_root_body_means_registration():
    chain = TrackedChain(_hand(), ["ZF_DIP", "DAU_DIP"])
    assert chain.anchor is None and chain.registration is not None
    assert len(chain.geometry_parameters([REGISTRATION])) == 2


def test_unknown_body_lists_the_model_bodies():
    with pytest.raises(kinid.UnknownNameError) as info:
        TrackedChain(_hand(), ["ZF_MCP", "pinky"])
    assert "pinky" in str(info.value) and "ZF_PIP2" in str(info.value)
    assert "__tracker" not in str(info.value)
    with pytest.raises(kinid.UnknownNameError, match="available: .*axes"):
        TrackedChain(_hand(), ["ZF_MCP", "ZF_DIP"]).geometry_parameters(["axis"])


@pytest.mark.parametrize("root_motion", [True, False])
def test_predictions_reproduce_noise_free_data_at_the_true_geometry(root_motion):
    model = _hand()
    bodies = ["ZF_MCP", "ZF_PIP2", "ZF_PIP1", "ZF_DIP", "DAU_MCP", "DAU_PIP", "DAU_DIP"]
    recording, _, q = simulate(
        model, 200, noise_mm=0.0, noise_deg=0.0, seed=4, track=bodies, root_motion=root_motion
    )
    chain = TrackedChain(_hand(), bodies)
    dataset = PoseDataset(recording, chain)
    batch = dataset.batch(np.arange(200))
    pred = chain(torch.tensor(q), batch.anchor)
    assert torch.allclose(pred, batch.world, atol=1e-12)


def test_geometry_gradients_match_finite_differences():
    model = kinid.load_robot(REPO / "models" / "knee_3dof.xml")
    recording, _, q = simulate(model, 30, seed=1, track=["femur", "tibia"])
    chain = TrackedChain(kinid.load_robot(REPO / "models" / "knee_3dof.xml"), ["femur", "tibia"])
    dataset = PoseDataset(recording, chain, val_fraction=0.0)
    batch = dataset.batch(np.arange(30))
    params = chain.geometry_parameters(["axes", "positions", "tracker_offsets"])
    names = {id(p): n for n, p in chain.named_parameters()}
    keys = [names[id(p)] for p in params]
    values = tuple(p.detach().clone().requires_grad_(True) for p in params)

    def loss(*vals):
        state = dict(zip(keys, vals, strict=True))
        pred = torch.func.functional_call(chain, state, (torch.tensor(q), batch.anchor))
        return pose_residual(pred, batch.world, batch.mask).square().sum()

    assert torch.autograd.gradcheck(loss, values, eps=1e-6, atol=1e-4, rtol=1e-5)
