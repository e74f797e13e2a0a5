"""Geometry properties and gradients of every registered joint type (built-ins and a plugin's)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch.func import functional_call

import kinid
from kinid import KinematicModel
from kinid.geometry import np_quat_to_matrix
from kinid.model.joint_type import ROTATION
from kinid.model.spec import FrameSpec, JointSpec, ModelSpec
from kinid.plugins.manager import joint_types

BUILTIN_TYPES = ["revolute", "prismatic", "fixed", "ball", "free"]
ALL_TYPES = BUILTIN_TYPES + ["screw", "universal"]  # from tests/plugin_pkg, tests/universal_joint


@pytest.fixture(scope="module")
def registry():
    """Every joint type, the test plugins' screw and universal joints included (for this module)."""
    from kinid.plugins.manager import get_plugin_manager

    from . import universal_joint
    from .conftest import import_screw_plugin

    pm = get_plugin_manager()
    added = []
    for plugin, name in ((import_screw_plugin(), "screw"), (universal_joint, "universal")):
        if not pm.is_registered(plugin):
            pm.register(plugin, name=name)
            added.append(plugin)
    yield joint_types()
    for plugin in added:
        pm.unregister(plugin)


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
        params=_params(type_name, rng),
    )
    return spec


def _params(type_name: str, rng: np.random.Generator) -> dict:
    if type_name == "screw":
        return {"pitch": np.array(rng.uniform(-0.05, 0.05))}
    if type_name == "universal":
        return {"axis2": rng.normal(size=3)}
    return {}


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


@pytest.mark.parametrize("type_name", ALL_TYPES)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_rotations_fix_the_point_of_their_lines(registry, type_name, seed):
    """A rotation line's point moves only along its axis (by its pitch; hinges, balls: not)."""
    joint, rng = _joint(registry, type_name, seed)
    lines = joint.lines()
    if not lines or any(line.kind != ROTATION for line in lines):
        return  # nothing turns about a line
    assert all(np.array_equal(line.point, lines[0].point) for line in lines)  # one centre
    q = _random_q(joint, rng, 8)
    rot, trans = joint.transform(q)
    point = torch.tensor(lines[0].point)
    moved = (rot @ point) + trans - point
    if joint.ndof == 1 and lines[0].axis is not None:
        axis = torch.tensor(lines[0].axis)
        theta = q[:, 0] - joint.ref
        moved = moved - lines[0].pitch * theta[:, None] * axis
    torch.testing.assert_close(moved, torch.zeros_like(moved), atol=1e-12, rtol=0)


@pytest.mark.parametrize("type_name", ALL_TYPES)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_one_dof_joint_keeps_the_direction_of_its_line(registry, type_name, seed):
    joint, rng = _joint(registry, type_name, seed)
    lines = joint.lines()
    if joint.ndof != 1 or len(lines) != 1 or lines[0].axis is None:
        return
    rot, _ = joint.transform(_random_q(joint, rng, 8))
    axis = torch.tensor(lines[0].axis)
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


# --- the joint contract, over every registered type ---------------------------------------------


def _limited_joint(registry, type_name: str, seed: int):
    """A joint with limits on every DOF that can have them, and its random generator."""
    rng = np.random.default_rng(seed)
    spec = _random_spec(type_name, rng)
    low, high = (float(v) for v in sorted(rng.uniform(-1.5, 1.5, size=2)))
    if type_name == "ball":
        spec.range = (0.0, float(high) + 2.0)
    elif type_name not in ("free", "fixed"):
        spec.range = (spec.ref + low - 0.1, spec.ref + high + 0.1)
    if type_name == "universal":
        spec.attrs["universal:range2"] = f"{low - 0.2!r} {high + 0.2!r}"
    return registry.get(type_name)(spec), rng


def _unit(rng: np.random.Generator) -> np.ndarray:
    vector = rng.normal(size=3)
    return vector / np.linalg.norm(vector)


@pytest.mark.parametrize("type_name", ALL_TYPES)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_set_line_then_lines_gives_the_line_back(registry, type_name, seed):
    joint, rng = _joint(registry, type_name, seed)
    lines = joint.lines()
    for k, line in enumerate(lines):
        axis = None if line.axis is None else _unit(rng) * rng.uniform(0.5, 2.0)
        point = rng.normal(scale=0.2, size=3)
        joint.set_line(k, axis, point)
        back = joint.lines()[k]
        assert (back.kind, back.dof, back.slides) == (line.kind, line.dof, line.slides)
        np.testing.assert_allclose(back.point, point, atol=1e-15)
        if axis is None:
            assert back.axis is None
        else:
            np.testing.assert_allclose(back.axis, axis / np.linalg.norm(axis), atol=1e-15)
    with pytest.raises(kinid.ConfigError, match=f"has {len(lines)} line"):
        joint.set_line(len(lines), np.array([1.0, 0.0, 0.0]), np.zeros(3))


@pytest.mark.parametrize("type_name", ALL_TYPES)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_flip_sense_keeps_the_transform_and_the_limits(registry, type_name, seed):
    """``T_flipped(scale·q + offset) = T(q)``; the axis is reversed, the limits are mapped."""
    joint, rng = _limited_joint(registry, type_name, seed)
    q = _random_q(joint, rng, 6)
    for k, line in enumerate(joint.lines()):
        if line.axis is None or line.dof is None:
            with pytest.raises(kinid.ConfigError):
                joint.flip_sense(k)
            continue
        rot, trans = joint.transform(q)
        limits = joint.dof_limits()[line.dof]
        scale, offset = joint.flip_sense(k)
        q = q.clone()
        q[:, line.dof] = scale * q[:, line.dof] + offset
        rot_flipped, trans_flipped = joint.transform(q)
        torch.testing.assert_close(rot_flipped, rot, atol=1e-12, rtol=0)
        torch.testing.assert_close(trans_flipped, trans, atol=1e-12, rtol=0)
        np.testing.assert_allclose(joint.lines()[k].axis, -line.axis, atol=1e-15)
        mapped = sorted(scale * v + offset for v in limits)
        np.testing.assert_allclose(joint.dof_limits()[line.dof], mapped, atol=1e-15)


@pytest.mark.parametrize("type_name", ALL_TYPES)
def test_limits_and_kinds_have_one_entry_per_dof(registry, type_name):
    joint, _ = _limited_joint(registry, type_name, 5)
    limits = joint.dof_limits()
    assert len(limits) == len(joint.dof_kinds()) == joint.ndof
    for limit in limits:
        assert limit is None or limit[0] < limit[1]
    if joint.ndof and type_name != "free":
        assert all(limit is not None for limit in limits)  # every DOF got the file's limits


@pytest.mark.parametrize("type_name", ALL_TYPES)
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_conjugate_moves_the_joint_rigidly_or_not_at_all(registry, type_name, seed):
    joint, rng = _joint(registry, type_name, seed)
    motion = np.eye(4)
    motion[:3, :3] = np_quat_to_matrix(_quat(rng))
    motion[:3, 3] = rng.normal(scale=0.1, size=3)
    q = _random_q(joint, rng, 5)
    before = [t.detach().numpy() for t in joint.transform(q)]
    lines = joint.lines()
    if not joint.conjugate(motion):
        after = [t.detach().numpy() for t in joint.transform(q)]
        np.testing.assert_array_equal(after[0], before[0])
        np.testing.assert_array_equal(after[1], before[1])
        return
    rot, trans = (t.detach().numpy() for t in joint.transform(q))
    for m in range(len(q)):
        old = np.eye(4)
        old[:3, :3], old[:3, 3] = before[0][m], before[1][m]
        new = np.eye(4)
        new[:3, :3], new[:3, 3] = rot[m], trans[m]
        np.testing.assert_allclose(new, motion @ old @ np.linalg.inv(motion), atol=1e-12)
    for line, moved in zip(lines, joint.lines(), strict=True):
        np.testing.assert_allclose(moved.point, motion[:3, :3] @ line.point + motion[:3, 3])
        if line.axis is not None:
            np.testing.assert_allclose(moved.axis, motion[:3, :3] @ line.axis, atol=1e-12)


def _quat(rng: np.random.Generator) -> np.ndarray:
    quat = rng.normal(size=4)
    return quat / np.linalg.norm(quat)
