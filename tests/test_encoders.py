"""The built-in encoders: structure, options, starting outputs, a short run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import kinid
from kinid.geometry import so3_exp, so3_log
from kinid.identify.learning.training import TrainSettings
from kinid.identify.run import IdentifyConfig, identify
from kinid.identify.stages.prepare import PrepareStage
from kinid.tools.evaluate import compare_joints, summary
from kinid.tools.simulate import simulate

from .conftest import REPO, tilted_knee

HAND_BODIES = ["ZF_MCP", "ZF_PIP2", "ZF_PIP1", "ZF_DIP", "DAU_MCP", "DAU_PIP", "DAU_DIP"]


@pytest.fixture(scope="module")
def hand_recording():
    model = kinid.load_robot(REPO / "models" / "hand.xml")
    recording, _, _ = simulate(model, 300, seed=1, track=HAND_BODIES)
    return recording


def _prepared(recording, **config):
    config = IdentifyConfig(warmup_epochs=0, train=TrainSettings(epochs=0), **config)
    return identify(
        kinid.load_robot(REPO / "models" / "hand.xml"), recording, config, stages=(PrepareStage(),)
    )


def test_local_scope_groups_joints_by_the_tracked_body_they_move(hand_recording):
    run = _prepared(hand_recording)
    encoder = run.encoder
    names = run.model.joint_names
    groups = {
        run.chain.bodies[body]: [names[c] for c in columns]
        for body, columns in zip(encoder.local_bodies, encoder.local_columns, strict=True)
    }
    assert groups["DAU_MCP"] == ["ZF_MCP_to_DAU_CMC", "DAU_CMC_to_DAU_MCP"]  # untracked CMC body
    assert groups["ZF_DIP"] == ["ZF_PIP1_to_ZF_DIP"]
    assert encoder.global_columns == []
    latent = encoder(run.dataset.batch(run.dataset.train_frames[:8]))
    assert torch.allclose(latent.mean, run.model.qpos0().expand(8, -1), atol=0.05)
    # a network sees only its body's subtree: moving the thumb tip leaves the finger alone
    batch = run.dataset.batch(run.dataset.train_frames[:8])
    before = encoder(batch).mean
    batch.world[:, HAND_BODIES.index("DAU_DIP"), :, 3] += 0.05
    after = encoder(batch).mean
    moved = [n for i, n in enumerate(names) if not torch.allclose(before[:, i], after[:, i])]
    assert moved == [n for n in names if n.startswith(("DAU", "ZF_MCP_to_DAU"))]
    local = _prepared(hand_recording, encoder_options={"scope": "local"}).encoder
    batch = run.dataset.batch(run.dataset.train_frames[:8])
    before = local(batch).mean
    batch.world[:, HAND_BODIES.index("DAU_DIP"), :, 3] += 0.05
    after = local(batch).mean
    moved = [n for i, n in enumerate(names) if not torch.allclose(before[:, i], after[:, i])]
    assert moved == ["DAU_PIP_to_DAU_DIP"]


def test_reference_variant_and_variational_heads(hand_recording):
    run = _prepared(
        hand_recording,
        encoder_options={"input": "world", "scope": "all", "normalize": "false", "hidden": "32,16"},
    )
    assert run.encoder.local_bodies == [] and len(run.encoder.global_columns) == 7
    assert torch.all(run.encoder.input_std == 1)
    vae = _prepared(hand_recording, reg="vae")
    latent = vae.encoder(vae.dataset.batch(vae.dataset.train_frames[:4]))
    assert latent.logvar is not None and torch.allclose(
        latent.logvar, torch.full_like(latent.logvar, -6.0), atol=0.1
    )


@pytest.mark.parametrize(
    "options, message",
    [
        ({"scope": "local", "input": "world"}, "scope=local needs input=tree"),
        ({"scope": "subtree", "input": "relative"}, "scope=subtree needs input=tree"),
        ({"hidden": "0,3"}, "positive integers"),
        ({"activation": "gelu"}, "expected one of leaky_relu"),
        ({"precision": "half"}, "expected one of float32, float64"),
    ],
)
def test_bad_options_are_refused(hand_recording, options, message):
    with pytest.raises(kinid.ConfigError, match=message):
        _prepared(hand_recording, encoder_options=options)


def test_direct_encoder_warm_start_solves_ik(hand_recording):
    run = _prepared(hand_recording, encoder="direct")
    batch = run.dataset.batch(run.dataset.train_frames)
    assert run.encoder.warm_start(run.chain, batch)
    pred = run.chain(run.encoder(batch).mean, batch.anchor)
    error = (pred - batch.world)[..., 3].norm(dim=-1)[batch.mask]
    assert float(error.max().detach()) < 0.005  # noise 0.5 mm per axis: IK reaches the data


def test_a_short_run_of_the_direct_encoder_finds_the_knee_axis(short_knee):
    """The fast counterpart of ``test_identify.py::test_direct_encoder_recovers_the_axis``.

    1000 frames, the axis 8° off, 10 epochs without the refinement: the per-frame angles,
    warm-started by IK, and the geometry are what moves.
    """
    recording, truth = short_knee
    train = TrainSettings(epochs=10, batch_size=64, geometry_lr=3e-3)
    config = IdentifyConfig(encoder="direct", seed=0, refine=False, train=train)
    run = identify(tilted_knee(8.0), recording, config)
    assert run.refinement is None
    assert summary(compare_joints(run.report, truth))["max_axis_deg"] < 1.0
    assert run.warmup.history == []  # warm-started by inverse kinematics, no warm-up epochs
    assert np.isfinite(run.angles).all()


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3),
    st.floats(0.0, 3.1),
)
def test_so3_log_inverts_exp(axis, angle):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    rotvec = torch.tensor(axis * angle).unsqueeze(0)
    back = so3_log(so3_exp(rotvec))
    assert torch.allclose(back, rotvec, atol=1e-7)


@pytest.mark.parametrize(
    ("config", "hidden"),
    [
        ({}, [128, 128, 64]),  # a refinement follows: the refit's narrower network
        ({"refine": False}, [256, 256, 128, 64]),  # the encoder is the result: the reference's
        ({"encoder_options": {"hidden": "32,16"}}, [32, 16]),  # given: kept
    ],
)
def test_the_mlp_widths_follow_the_pipeline_unless_given(hand_recording, config, hidden):
    run = _prepared(hand_recording, **config)
    assert list(run.encoder.options["hidden"]) == hidden
    assert [w.shape[-1] for w in run.encoder.local.weights][:-1] == hidden


def test_the_mlp_reuses_the_training_inputs_only_for_the_same_poses(hand_recording):
    run = _prepared(hand_recording)
    encoder = run.encoder
    batch = run.dataset.batch(run.dataset.train_frames[5:40])
    cached = encoder(batch).mean
    table, encoder._train_inputs = encoder._train_inputs, None
    computed = encoder(batch).mean
    encoder._train_inputs = table
    assert torch.equal(cached, computed)  # the table holds what the features give
    batch.world[:, 2, :, 3] += 0.01  # an edited batch of training frames: computed afresh
    moved = encoder(batch).mean
    encoder._train_inputs = None
    assert torch.equal(moved, encoder(batch).mean) and not torch.equal(moved, cached)
