"""Geometry properties and gradients of every registered joint type (built-ins and a plugin's)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch.func import functional_call

from kinid import KinematicModel
from kinid.geometry import np_quat_to_matrix
from kinid.model.spec import FrameSpec, JointSpec, ModelSpec
from kinid.plugins.manager import joint_types

BUILTIN_TYPES = ["revolute", "prismatic", "fixed", "ball", "free"]
ALL_TYPES = BUILTIN_TYPES + ["screw"]  # screw comes from tests/plugin_pkg


@pytest.fixture(scope="module")
def registry():
    """Every joint type, the test package's screw joint included (registered for this module)."""
    from kinid.plugins.manager import get_plugin_manager

    from .conftest import import_screw_plugin

    kinid_screw = import_screw_plugin()

    pm = get_plugin_manager()
    added = not pm.is_registered(kinid_screw)
    if added:
        pm.register(kinid_screw, name="screw")
    yield joint_types()
    if added:
        pm.unregister(kinid_screw)


def test_every_registered_type_is_covered(registry):
    assert sorted(registry.names()) == sorted(ALL_TYPES)


def _random_spec(type_name: str, rng: np.random.Generator, ref: bool = True) -> JointSpec:
    axis = rng.normal(size=3)
    spec = JointSpec(
        name="j",
        type=type_name,
        axis=axis,
        pos=rng.normal(scale=0.2, size=3),
        ref=float(rng.uniform(-1, 1)) if ref else 0.0,
        params={"pitch": np.array(rng.uniform(-0.05, 0.05))} if type_name == "screw" else {},
    )
    return spec


def _joint(registry, type_name: str, seed: int, ref: bool = True):
    rng = np.random.default_rng(seed)
    return registry.get(type_name)(_random_spec(type_name, rng, ref)), rng


def _random_q(joint, rng: np.random.Generator, m: int) -> torch.Tensor:
    q = rng.uniform(-1.5, 1.5, size=(m, joint.ndof)) / max(1, np.sqrt(joint.ndof))
    return torch.tensor(q) + joint.qpos0()


@pytest.mark.parametrize("type_name", ALL_TYPES)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_transform_is_rigid(registry, type_name, seed):
    joint, rng = _joint(registry, type_name, seed)
    rot, trans = joint.transform(_random_q(joint, rng, 8))
    assert rot.shape == (8, 3, 3) and trans.shape == (8, 3)
    eye = torch.eye(3, dtype=torch.float64)
    torch.testing.assert_close(rot @ rot.transpose(-1, -2), eye.expand(8, 3, 3), atol=1e-12, rtol=0)
    torch.testing.assert_close(torch.linalg.det(rot), torch.ones(8, dtype=torch.float64))
    assert torch.isfinite(trans).all()


@pytest.mark.parametrize("type_name", ALL_TYPES)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_identity_at_qpos0(registry, type_name, seed):
    joint, _ = _joint(registry, type_name, seed)
    rot, trans = joint.transform(joint.qpos0()[None])
    torch.testing.assert_close(rot[0], torch.eye(3, dtype=torch.float64), atol=1e-14, rtol=0)
    torch.testing.assert_close(trans[0], torch.zeros(3, dtype=torch.float64), atol=1e-14, rtol=0)


@pytest.mark.parametrize("type_name", ["revolute", "ball", "screw"])
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_rotating_joints_fix_their_point(registry, type_name, seed):
    joint, rng = _joint(registry, type_name, seed)
    rot, trans = joint.transform(_random_q(joint, rng, 8))
    point = joint.point.detach()
    moved = (rot @ point) + trans - point
    if type_name == "screw":  # a screw moves its axis points along the axis only
        axis = joint.to_spec().axis
        moved = moved - (moved @ torch.tensor(axis))[:, None] * torch.tensor(axis)
    torch.testing.assert_close(moved, torch.zeros_like(moved), atol=1e-12, rtol=0)


@pytest.mark.parametrize("type_name", ["revolute", "prismatic", "screw"])
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_axis_direction_is_invariant(registry, type_name, seed):
    joint, rng = _joint(registry, type_name, seed)
    rot, _ = joint.transform(_random_q(joint, rng, 8))
    axis = torch.tensor(joint.to_spec().axis)
    torch.testing.assert_close(rot @ axis, axis.expand(8, 3), atol=1e-12, rtol=0)


@pytest.mark.parametrize("type_name", [t for t in ALL_TYPES if t != "free"])
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_model_composes_fixed_transforms_and_joint(registry, type_name, seed):
    rng = np.random.default_rng(seed)
    spec = _random_spec(type_name, rng)

    def random_pose():
        quat = rng.normal(size=4)
        return rng.normal(size=3), quat / np.linalg.norm(quat)

    (p0, q0), (p1, q1) = random_pose(), random_pose()
    model_spec = ModelSpec(
        "m",
        [
            FrameSpec("root", None, pos=p0, quat=q0),
            FrameSpec("child", "root", pos=p1, quat=q1, joints=[spec]),
        ],
    )
    model = KinematicModel(model_spec, registry=registry)
    joint = model.joint("j")
    q = _random_q(joint, rng, 5)
    pose = model(q)["child"].detach().numpy()
    rot, trans = (t.detach().numpy() for t in joint.transform(q))
    for k in range(5):
        a = np.eye(4)
        a[:3, :3], a[:3, 3] = np_quat_to_matrix(q0), p0
        b = np.eye(4)
        b[:3, :3], b[:3, 3] = np_quat_to_matrix(q1), p1
        c = np.eye(4)
        c[:3, :3], c[:3, 3] = rot[k], trans[k]
        np.testing.assert_allclose(pose[k], a @ b @ c, atol=1e-12)


class _Transform(torch.nn.Module):
    """Exposes a joint's ``transform`` as ``forward`` for ``functional_call``."""

    def __init__(self, joint):
        super().__init__()
        self.joint = joint

    def forward(self, q):
        return self.joint.transform(q)


@pytest.mark.parametrize(
    "type_name", [t for t in ALL_TYPES if t != "fixed"]
)  # fixed: nothing to vary
def test_gradcheck_q_and_parameters(registry, type_name):
    joint, rng = _joint(registry, type_name, 7)
    wrapper = _Transform(joint)
    names = [name for name, _ in wrapper.named_parameters()]
    params = [p.detach().clone().requires_grad_(True) for _, p in wrapper.named_parameters()]
    q = _random_q(joint, rng, 3).requires_grad_(joint.ndof > 0)

    def fn(q, *values):
        return functional_call(wrapper, dict(zip(names, values, strict=True)), (q,))

    assert torch.autograd.gradcheck(fn, (q, *params), eps=1e-6, atol=1e-7)


@pytest.mark.parametrize("type_name", [t for t in ALL_TYPES if t != "fixed"])
def test_gradients_finite_at_identity(registry, type_name):
    joint, _ = _joint(registry, type_name, 3, ref=False)
    q = joint.qpos0()[None].clone().requires_grad_(joint.ndof > 0)
    rot, trans = joint.transform(q)
    (rot.sum() + trans.sum() + (rot**2).sum()).backward()
    for name, param in joint.named_parameters():
        assert param.grad is not None and torch.isfinite(param.grad).all(), name
    if joint.ndof:
        assert torch.isfinite(q.grad).all()


def test_ball_rotation_vector_matches_axis_angle(registry):
    joint = registry.get("ball")(JointSpec("b", "ball", pos=[0, 0, 0]))
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for angle in (0.0, 1e-9, 1e-4, 0.7, 3.0):
        rot, _ = joint.transform(torch.tensor(axis * angle)[None])
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        expected = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        np.testing.assert_allclose(rot[0].numpy(), expected, atol=1e-15)


def test_free_joint_transform_is_pose_of_its_vector(registry):
    joint = registry.get("free")(JointSpec("f", "free"))
    rot, trans = joint.transform(torch.tensor([[0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2]]))
    np.testing.assert_allclose(trans[0].numpy(), [0.1, 0.2, 0.3])
    np.testing.assert_allclose(rot[0].numpy(), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    assert joint.dof_names() == []  # a floating base owns no columns of q
