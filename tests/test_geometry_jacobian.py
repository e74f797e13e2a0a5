"""The refinement's Jacobians along the tree agree with forward-mode AD through the whole chain.

Every case evaluates the refinement's weighted residual (``refine``'s ``weighted_on``) at a
random geometry θ (random, non-unit tracker quaternions included) and random q, with random
weights and some pairs masked out, and compares :func:`residual_jacobians` with
:func:`kinid.identify.refinement.ik.forward_jacobian` on it, in float64.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from kinid_plugins.classes.revolute import RevoluteJoint

import kinid
from kinid.geometry import quat_to_matrix
from kinid.identify.batch import Batch
from kinid.identify.chain import REGISTRATION, TrackedChain
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.metrics import pose_residual
from kinid.identify.refinement.geometry_jacobian import (
    entries_per_frame,
    residual_jacobian_blocks,
    residual_jacobian_chunks,
    residual_jacobians,
)
from kinid.identify.refinement.ik import forward_jacobian
from kinid.identify.refinement.jacobian_blocks import ChunkJacobian
from kinid.identify.refinement.local_jacobians import (
    UnsupportedChain,
    chain_factors,
    quat_matrix_derivative,
)
from kinid.model.kinematic_model import TRACKER

from . import universal_joint
from .conftest import REPO
from .test_joint_contract import ARM_URDF

GEOMETRY = ["axes", "positions", "tracker_offsets"]
HAND = ["ZF_MCP", "ZF_PIP2", "ZF_PIP1", "ZF_DIP", "DAU_MCP", "DAU_PIP", "DAU_DIP"]
FRAMES = 12
POS_SCALE, ROT_SCALE = 2e-3, 0.01

MIXED_MJCF = """<mujoco model="mixed">
  <worldbody>
    <body name="base" pos="0.1 0.2 0.3" quat="0.9 0.1 0.2 0.3">
      <freejoint name="root"/>
      <body name="upper" pos="0.05 0 0.1">
        <joint name="shoulder" type="ball" pos="0.01 0.02 0"/>
        <body name="slider" pos="0 0.1 0" euler="10 20 30">
          <joint name="slide" type="slide" axis="0.1 1 0.2"/>
          <body name="lower" pos="0 0.05 0.02">
            <joint name="elbow" type="hinge" axis="1 0.1 0" pos="0 0.01 0" ref="0.2"/>
            <joint name="twist" type="hinge" axis="0 0.1 1" pos="0.01 0 0"/>
          </body>
        </body>
      </body>
    </body>
    <body name="side" pos="-0.1 0 0.2">
      <joint name="side_hinge" type="hinge" axis="0 1 0.2" pos="0 0 0.05"/>
    </body>
  </worldbody>
</mujoco>
"""


def reference(chain, params, theta, q, batch, sqrt_w):
    """The refinement's weighted residual and its Jacobians by forward-mode AD (as refine does)."""
    lookup = {id(p): name for name, p in chain.named_parameters()}
    names = [lookup[id(p)] for p in params]
    sizes, shapes = [p.numel() for p in params], [p.shape for p in params]

    def weighted(tt, qq):
        values = [v.reshape(s) for v, s in zip(tt.split(sizes), shapes, strict=True)]
        pred = torch.func.functional_call(
            chain, dict(zip(names, values, strict=True)), (qq, batch.anchor)
        )
        out = pose_residual(pred, batch.world, batch.mask, POS_SCALE, ROT_SCALE)
        return (out if sqrt_w is None else out * sqrt_w).reshape(qq.shape[0], -1)

    with torch.no_grad():
        jq = forward_jacobian(lambda qq: weighted(theta, qq), q)
        jt = forward_jacobian(lambda tt: weighted(tt, q), theta)
        return weighted(theta, q), jt, jq


def _random_trackers(chain: TrackedChain, rng: np.random.Generator) -> None:
    """Random offsets (raw quaternions of norm 0.5-2) on every tracker and the registration."""
    model = chain.model
    transforms = [model.frame_transforms[model.frame_names.index(t)] for t in chain.trackers]
    if chain.registration is not None:
        transforms.append(chain.registration)
    with torch.no_grad():
        for transform in transforms:
            quat = rng.normal(size=4)
            transform.quat_raw.copy_(
                torch.tensor(quat / np.linalg.norm(quat) * rng.uniform(0.5, 2))
            )
            transform.pos.copy_(torch.tensor(rng.normal(scale=0.03, size=3)))


def _synthetic_batch(chain: TrackedChain, q: torch.Tensor, rng: np.random.Generator) -> Batch:
    """Measured poses: the chain's at ``q``, moved by a random world motion, plus noise."""
    c = q.shape[0]
    with torch.no_grad():
        model_world = chain.model.forward_affine(q, frames=chain.trackers)
    poses = torch.stack([model_world[t] for t in chain.trackers], dim=1)  # (c, n, 3, 4)
    rot = quat_to_matrix(torch.tensor(rng.normal(size=(c, 4))))
    world = rot[:, None] @ poses + torch.tensor(rng.normal(scale=0.01, size=(c, 1, 3, 4)))
    index = torch.arange(c)
    anchor = None if chain.anchor is None else world[:, chain.anchor]
    mask = torch.ones(c, len(chain.bodies), dtype=torch.bool)
    return Batch(world, world, mask, anchor, index, index)


def _case(name: str, rng: np.random.Generator, tmp_path):
    """``(chain, params, batch)`` of a named case."""
    groups = GEOMETRY
    if name in ("hand", "hand_registered"):
        model = kinid.load_robot(REPO / "models" / "hand.urdf")
        recording = kinid.read_recording(REPO / "models" / "hand_demo.npz")
        bodies = HAND if name == "hand" else ["ZF_PIP1", "ZF_DIP", "DAU_MCP", "DAU_DIP"]
        chain = TrackedChain(model, bodies)
        dataset = PoseDataset(recording, chain, val_fraction=0.0)
        batch = dataset.batch(rng.choice(dataset.train_frames, FRAMES, replace=False))
        groups = GEOMETRY + [REGISTRATION] if name == "hand_registered" else GEOMETRY
    else:
        if name == "knee_3dof":
            model, bodies = kinid.load_robot(REPO / "models" / "knee_3dof.xml"), ["femur", "tibia"]
        elif name == "finger_4dof":
            model = kinid.load_robot(REPO / "models" / "finger_4dof.urdf")
            bodies = ["metacarpal", "proximal", "middle", "distal"]
        elif name == "mixed":
            (tmp_path / "mixed.xml").write_text(MIXED_MJCF)
            model = kinid.load_robot(tmp_path / "mixed.xml")
            bodies = ["base", "upper", "lower", "side"]  # "side" is not below the anchor
            groups = [*GEOMETRY, "body_transforms"]
        elif name == "mimic":
            model = kinid.load_robot(REPO / "tests" / "models" / "urdf" / "mimic.urdf")
            bodies = ["palm", "finger_a", "finger_b", "finger_c"]
        else:  # universal: a third-party two-DOF joint
            (tmp_path / "arm.urdf").write_text(ARM_URDF)
            model, bodies = kinid.load_robot(tmp_path / "arm.urdf"), ["upper", "mid", "hand"]
        chain = TrackedChain(model, bodies)
        q = torch.tensor(rng.normal(scale=0.5, size=(FRAMES, model.n_dof)))
        batch = _synthetic_batch(chain, q, rng)
    _random_trackers(chain, rng)
    missing = torch.tensor(rng.random(batch.mask.shape) < 0.2)
    batch = dataclasses.replace(batch, mask=batch.mask & ~missing)
    return chain, chain.geometry_parameters(groups), batch


def _inputs(chain, params, batch, rng, weights=True):
    """θ near the chain's values, random q and random √weights."""
    theta = torch.cat([p.detach().reshape(-1) for p in params])
    theta = theta + torch.tensor(rng.normal(scale=0.02, size=theta.shape))
    q = torch.tensor(rng.normal(scale=0.5, size=(len(batch), chain.model.n_dof)))
    sqrt_w = torch.tensor(rng.uniform(0.2, 1.5, size=(len(batch), len(chain.bodies), 1)))
    return theta, q, (sqrt_w if weights else None)


def _assert_close(fast, slow, rtol=1e-10):
    for name, a, b in zip(("residual", "jt", "jq"), fast, slow, strict=True):
        assert a.shape == b.shape, name
        scale = float(b.abs().max().clamp(min=1e-300))
        assert float((a - b).abs().max()) <= rtol * scale, name


CASES = ["hand", "hand_registered", "knee_3dof", "finger_4dof", "mixed", "mimic", "universal"]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("name", CASES)
def test_jacobians_match_forward_mode_ad(name, seed, register_plugin, tmp_path):
    """Seed 0 with random weights, seed 1 without (None); 20 % of the pairs masked out."""
    if name == "universal":
        register_plugin(universal_joint, name="universal")
    rng = np.random.default_rng([seed, CASES.index(name)])
    chain, params, batch = _case(name, rng, tmp_path)
    chain_factors(chain, params)  # the fast path, not the fallback
    theta, q, sqrt_w = _inputs(chain, params, batch, rng, weights=seed == 0)
    before = {n: p.detach().clone() for n, p in chain.named_parameters()}
    fast = residual_jacobians(chain, params, theta, q, batch, sqrt_w, POS_SCALE, ROT_SCALE)
    _assert_close(fast, reference(chain, params, theta, q, batch, sqrt_w))
    assert all(torch.equal(p, before[n]) for n, p in chain.named_parameters())  # not moved
    residual, jt, jq = fast
    missing = ~batch.mask.repeat_interleave(12, dim=1)  # (c, k)
    assert bool(missing.any()) and float(jt[missing].abs().max()) == 0.0
    assert float(jq[missing].abs().max()) == 0.0 and float(residual[missing].abs().max()) == 0.0


def test_a_mimic_joint_below_its_leader_adds_both_motions_to_the_leaders_column(tmp_path):
    rng = np.random.default_rng(5)
    chain, params, batch = _case("mimic", rng, tmp_path)
    plan = chain_factors(chain, params)
    leader = chain.model.joint_columns("finger_a_joint")[0]
    readers = [f for f in plan.factors if leader in f.q_columns]
    assert len(readers) == 3 and sum(f.mimic is not None for f in readers) == 2
    theta, q, sqrt_w = _inputs(chain, params, batch, rng)
    fast = residual_jacobians(chain, params, theta, q, batch, sqrt_w, POS_SCALE, ROT_SCALE)
    _assert_close(fast, reference(chain, params, theta, q, batch, sqrt_w))


@pytest.mark.parametrize("name", ["hand", "mimic"])
def test_chunks_give_what_one_call_per_chunk_gives(name, tmp_path):
    rng = np.random.default_rng(11)
    chain, params, batch = _case(name, rng, tmp_path)
    theta, q, sqrt_w = _inputs(chain, params, batch, rng)
    pieces = [slice(0, 5), slice(5, 6), slice(6, FRAMES)]
    chunks = residual_jacobian_chunks(
        chain, params, theta, q, batch, pieces, sqrt_w, POS_SCALE, ROT_SCALE
    )
    with torch.enable_grad():
        for rows, fast in zip(pieces, chunks, strict=True):
            assert torch.is_grad_enabled()  # the caller's grad mode, between chunks
            slow = reference(chain, params, theta, q[rows], batch[rows], sqrt_w[rows])
            _assert_close(fast, slow)


def test_learned_body_transforms_and_a_parameter_subset(tmp_path):
    rng = np.random.default_rng(7)
    chain, _, batch = _case("knee_3dof", rng, tmp_path)
    for groups in (["body_transforms", "tracker_offsets"], ["axes"]):
        params = chain.geometry_parameters(groups)
        theta, q, sqrt_w = _inputs(chain, params, batch, rng)
        fast = residual_jacobians(chain, params, theta, q, batch, sqrt_w, POS_SCALE, ROT_SCALE)
        _assert_close(fast, reference(chain, params, theta, q, batch, sqrt_w))


class _Branchy(RevoluteJoint):
    """A hinge that refuses to run under ``vmap`` (as one with unsupported operations would)."""

    type_name = "branchy_hinge"
    aliases = ()
    mjcf_types = ()
    urdf_types = ()
    vmapped = 0

    def linear_terms(self, q):
        stack = torch._C._functorch.get_interpreter_stack() or []
        if any(level.key() == torch._C._functorch.TransformType.Vmap for level in stack):
            type(self).vmapped += 1
            raise RuntimeError("vmap: this joint cannot be batched")
        return super().linear_terms(q)

    def linear_terms_derivatives(self, q):
        return None  # as a third-party type without closed forms: forward-mode AD


class _BranchyPlugin:
    @staticmethod
    @kinid.hookimpl
    def register_joint_types(register):
        register(_Branchy)


def test_a_joint_that_cannot_be_vmapped_is_differentiated_column_by_column(register_plugin):
    register_plugin(_BranchyPlugin, name="branchy")
    _Branchy.vmapped = 0
    spec = kinid.load_robot(REPO / "models" / "knee_3dof.xml").to_spec()
    for frame in spec.frames:
        for joint in frame.joints:
            joint.type = "branchy_hinge"
    model = kinid.KinematicModel(spec)
    assert isinstance(model.joint("knee_varus"), _Branchy)
    chain = TrackedChain(model, ["femur", "tibia"])
    rng = np.random.default_rng(3)
    batch = _synthetic_batch(chain, torch.tensor(rng.normal(size=(FRAMES, 3))), rng)
    params = chain.geometry_parameters(GEOMETRY)
    theta, q, sqrt_w = _inputs(chain, params, batch, rng)
    fast = residual_jacobians(chain, params, theta, q, batch, sqrt_w, POS_SCALE, ROT_SCALE)
    assert _Branchy.vmapped == 3  # each joint tried once, then one column at a time
    _assert_close(fast, reference(chain, params, theta, q, batch, sqrt_w))


class _ShiftedChain(TrackedChain):
    """A chain whose prediction is not the plain one: the fast path does not apply."""

    def forward(self, q, anchor_pose=None):
        return super().forward(q, anchor_pose) * 1.5


def test_a_chain_of_another_structure_falls_back_to_forward_mode_ad(tmp_path):
    rng = np.random.default_rng(4)
    model = kinid.load_robot(REPO / "models" / "knee_3dof.xml")
    chain = _ShiftedChain(model, ["femur", "tibia"])
    with pytest.raises(UnsupportedChain):
        chain_factors(chain, chain.geometry_parameters(GEOMETRY))
    batch = _synthetic_batch(chain, torch.tensor(rng.normal(size=(FRAMES, 3))), rng)
    params = chain.geometry_parameters(GEOMETRY)
    theta, q, sqrt_w = _inputs(chain, params, batch, rng)
    fast = residual_jacobians(chain, params, theta, q, batch, sqrt_w, POS_SCALE, ROT_SCALE)
    _assert_close(fast, reference(chain, params, theta, q, batch, sqrt_w), rtol=0.0)
    rows = slice(3, 9)
    (chunk,) = residual_jacobian_chunks(
        chain, params, theta, q, batch, [rows], sqrt_w, POS_SCALE, ROT_SCALE
    )
    _assert_close(chunk, reference(chain, params, theta, q[rows], batch[rows], sqrt_w[rows]))


def test_the_anchor_tracker_is_frozen_and_every_tracker_is_a_factor():
    model = kinid.load_robot(REPO / "models" / "hand.urdf")
    chain = TrackedChain(model, HAND)
    plan = chain_factors(chain, chain.geometry_parameters(GEOMETRY))
    tracker_factors = [
        f for f in plan.factors if f.bodies and len(f.bodies) == 1 and f.motion is None
    ]
    assert len(plan.ends) == len(HAND)
    assert all(model.frame_kind(t) == TRACKER for t in chain.trackers)
    assert sum(bool(f.theta) for f in tracker_factors) == len(HAND) - 1  # the anchor's is frozen


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1)
)
def test_the_quaternion_derivative_matches_autodiff(values):
    quat = torch.tensor(values, dtype=torch.float64)
    expected = torch.func.jacfwd(quat_to_matrix)(quat).movedim(-1, 0)  # (4, 3, 3)
    assert torch.allclose(quat_matrix_derivative(quat), expected, atol=1e-12, rtol=1e-10)


@pytest.mark.parametrize("name", ["hand", "hand_registered", "mimic", "universal"])
def test_body_blocks_give_the_dense_normal_equations_and_products(name, register_plugin, tmp_path):
    """Per-body blocks: the same JᵀJ, Jᵀr and J·δ, Jᵀy as the dense Jacobians (mimic sums)."""
    if name == "universal":
        register_plugin(universal_joint, name="universal")
    rng = np.random.default_rng([17, CASES.index(name)])
    chain, params, batch = _case(name, rng, tmp_path)
    theta, q, sqrt_w = _inputs(chain, params, batch, rng)
    (chunk,) = residual_jacobian_blocks(
        chain, params, theta, q, batch, [slice(0, FRAMES)], sqrt_w, POS_SCALE, ROT_SCALE
    )
    assert len(chunk.blocks) > 1  # one per body that moves
    held = sum(b.jt[0].numel() + b.jq[0].numel() for b in chunk.blocks)
    assert entries_per_frame(chain, params, q.shape[1]) == held  # what chunks are sized by
    jt, jq = chunk.dense()
    _assert_close((chunk.residual, jt, jq), reference(chain, params, theta, q, batch, sqrt_w))
    blocked = (chunk, ChunkJacobian.from_dense(chunk.residual, jt, jq))
    r = chunk.residual
    want = {
        "u": jq.transpose(1, 2) @ jq,
        "w": jt.transpose(1, 2) @ jq,
        "v": jt.reshape(-1, jt.shape[-1]).T @ jt.reshape(-1, jt.shape[-1]),
        "g_q": (jq.transpose(1, 2) @ r.unsqueeze(-1)).squeeze(-1),
        "scores": (r.unsqueeze(1) @ jt).squeeze(1),
    }
    step_t = torch.tensor(rng.normal(size=jt.shape[-1]))
    step_q = torch.tensor(rng.normal(size=q.shape))
    y = torch.tensor(rng.normal(size=r.shape))
    for jacobian in blocked:
        terms = jacobian.normal_terms()
        for key, value in want.items():
            torch.testing.assert_close(getattr(terms, key), value, rtol=1e-12, atol=1e-9)
        moved = jt @ step_t + (jq @ step_q.unsqueeze(-1)).squeeze(-1)
        torch.testing.assert_close(jacobian.apply(step_t, step_q), moved, rtol=1e-12, atol=1e-9)
        g_t, g_q = jacobian.apply_transpose(y)
        torch.testing.assert_close(g_t, y.reshape(-1) @ jt.reshape(-1, jt.shape[-1]))
        torch.testing.assert_close(g_q, (jq.transpose(1, 2) @ y.unsqueeze(-1)).squeeze(-1))
