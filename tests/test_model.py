"""KinematicModel behaviour: q layout, parameter groups, trackers, dtypes, mimic, floating roots."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.func import functional_call

from kinid import KinematicModel, ModelStructureError, UnknownNameError
from kinid.geometry import np_quat_to_matrix
from kinid.model.spec import FrameSpec, JointSpec, MimicSpec, ModelSpec


def _chain_spec() -> ModelSpec:
    return ModelSpec(
        "chain",
        [
            FrameSpec("base", None, pos=[0, 0, 0.1]),
            FrameSpec(
                "upper",
                "base",
                pos=[0, 0, 0.3],
                quat=[0.9, 0.1, 0.3, 0.0],
                joints=[
                    JointSpec("j1", "revolute", axis=[0, 0, 1], pos=[0.01, 0, 0], ref=0.2),
                    JointSpec("j2", "ball", pos=[0, 0.02, 0]),
                ],
            ),
            FrameSpec(
                "lower",
                "upper",
                pos=[0.25, 0, 0],
                joints=[JointSpec("j3", "prismatic", axis=[1, 1, 0])],
            ),
            FrameSpec(
                "tip",
                "lower",
                pos=[0.1, 0, 0],
                joints=[
                    JointSpec("j4", "revolute", axis=[0, 1, 0], mimic=MimicSpec("j1", 2.0, 0.1))
                ],
            ),
            FrameSpec("marker", "tip", pos=[0.01, 0.02, 0.03], kind="site"),
        ],
    )


def test_joint_names_and_columns():
    model = KinematicModel(_chain_spec())
    assert model.joint_names == ["j1", "j2.rx", "j2.ry", "j2.rz", "j3"]
    assert model.joint_columns("j2") == (1, 2, 3)
    assert model.joint_columns("j4") == ()
    assert model.mimic_of("j4") == ("j1", 2.0, 0.1)
    torch.testing.assert_close(model.qpos0(), torch.tensor([0.2, 0, 0, 0, 0], dtype=torch.float64))


def test_file_pose_at_qpos0():
    model = KinematicModel(_chain_spec())
    pose = model(model.qpos0())["upper"]
    quat = _chain_spec().frames[1].quat
    torch.testing.assert_close(pose[:3, 3], torch.tensor([0, 0, 0.4], dtype=torch.float64))
    torch.testing.assert_close(pose[:3, :3], torch.tensor(np_quat_to_matrix(quat)))


def test_mimic_follows_leader():
    spec = _chain_spec()
    model = KinematicModel(spec)
    q = torch.tensor([[0.5, 0.1, -0.2, 0.3, 0.05]], dtype=torch.float64)
    # the same tree without mimic, j4 an independent joint set to 2*0.5+0.1
    spec.frames[3].joints[0].mimic = None
    free = KinematicModel(spec)
    q_free = torch.cat([q, torch.tensor([[2 * 0.5 + 0.1]], dtype=torch.float64)], dim=1)
    torch.testing.assert_close(model(q)["marker"], free(q_free)["marker"])


def test_batch_shapes_frames_subset_and_single_q():
    model = KinematicModel(_chain_spec())
    q = torch.randn(7, model.n_dof, dtype=torch.float64)
    full = model(q)
    assert set(full) == {"base", "upper", "lower", "tip", "marker"}
    assert all(v.shape == (7, 4, 4) for v in full.values())
    sub = model(q, frames=["marker"])
    assert list(sub) == ["marker"]
    torch.testing.assert_close(sub["marker"], full["marker"])
    torch.testing.assert_close(model(q[2])["tip"], full["tip"][2])


def test_float32_and_dtype_conversion():
    model = KinematicModel(_chain_spec())
    q = torch.randn(4, model.n_dof, dtype=torch.float64)
    ref = model(q)["marker"]
    model32 = KinematicModel(_chain_spec()).to(torch.float32)
    out = model32(q.float())["marker"]
    assert out.dtype == torch.float32
    torch.testing.assert_close(out.double(), ref, atol=1e-5, rtol=0)


def test_wrong_q_shape_names_the_joints():
    model = KinematicModel(_chain_spec())
    with pytest.raises(ValueError, match=r"\(m, 5\).*j1"):
        model(torch.zeros(3, 4))


def test_parameter_groups_and_freezing():
    model = KinematicModel(_chain_spec())
    model.add_tracker("lower", pos=[0.01, 0, 0])
    groups = model.parameter_groups()
    assert set(groups) >= {"axes", "positions", "body_transforms", "tracker_offsets"}
    assert len(groups["axes"]) == 3  # j1, j3, j4
    assert len(groups["positions"]) == 3  # j1, j2, j4 points
    assert len(groups["tracker_offsets"]) == 2
    every = {id(p) for ps in groups.values() for p in ps}
    assert every == {id(p) for p in model.parameters()}
    model.freeze("axes", "tracker_offsets")
    assert not any(p.requires_grad for p in groups["axes"] + groups["tracker_offsets"])
    assert all(p.requires_grad for p in groups["positions"] + groups["body_transforms"])
    model.unfreeze("axes")
    assert all(p.requires_grad for p in groups["axes"])
    model.freeze()
    assert not any(p.requires_grad for p in model.parameters())
    with pytest.raises(UnknownNameError, match="unknown parameter group 'axis'; available: axes"):
        model.freeze("axis")


def test_tracker_is_a_learnable_offset_frame():
    model = KinematicModel(_chain_spec())
    name = model.add_tracker(
        "lower", name="cluster", pos=[0.0, 0.05, 0.0], quat=[0.0, 1.0, 0.0, 0.0]
    )
    q = torch.randn(3, model.n_dof, dtype=torch.float64)
    out = model(q)
    flip = torch.diag(torch.tensor([1.0, -1.0, -1.0, 1.0], dtype=torch.float64))
    flip[1, 3] = 0.05
    torch.testing.assert_close(out[name], out["lower"] @ flip)
    out[name].sum().backward()
    offset = model.parameter_groups()["tracker_offsets"]
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in offset)
    with pytest.raises(UnknownNameError, match="unknown body 'lowr'"):
        model.add_tracker("lowr")


def test_gradients_reach_every_parameter_and_are_finite_at_identity():
    spec = _chain_spec()
    spec.frames[1].quat = np.array([1.0, 0, 0, 0])
    model = KinematicModel(spec)
    q = model.qpos0()[None].clone()
    out = model(q)
    sum(v.sum() + (v**2).sum() for v in out.values()).backward()
    for name, param in model.named_parameters():
        assert param.grad is not None and torch.isfinite(param.grad).all(), name


def test_gradcheck_through_the_whole_model():
    model = KinematicModel(_chain_spec())
    names = [n for n, _ in model.named_parameters()]
    values = [p.detach().clone().requires_grad_(True) for _, p in model.named_parameters()]
    q = (torch.randn(2, model.n_dof, dtype=torch.float64) * 0.5).requires_grad_(True)

    def fn(q, *params):
        values = dict(zip(names, params, strict=True))
        return functional_call(model, values, (q,), {"frames": ["marker"]})["marker"]

    assert torch.autograd.gradcheck(fn, (q, *values), eps=1e-6, atol=1e-7)


def test_floating_root_follows_measured_pose():
    spec = ModelSpec(
        "floating",
        [
            FrameSpec("pelvis", None, pos=[0, 0, 1], joints=[JointSpec("root", "free")]),
            FrameSpec(
                "thigh",
                "pelvis",
                pos=[0, 0.1, 0],
                joints=[JointSpec("hip", "revolute", axis=[0, 1, 0])],
            ),
        ],
    )
    model = KinematicModel(spec)
    assert model.joint_names == ["hip"] and model.floating_bodies() == ["pelvis"]
    q = torch.tensor([[0.3], [0.6]], dtype=torch.float64)
    at_file = model(q)["pelvis"]
    torch.testing.assert_close(
        at_file[:, :3, 3], torch.tensor([[0, 0, 1.0]] * 2, dtype=torch.float64)
    )
    measured = torch.eye(4, dtype=torch.float64).repeat(2, 1, 1)
    measured[:, :3, 3] = torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    out = model(q, root_poses={"pelvis": measured})
    torch.testing.assert_close(out["pelvis"], measured)
    with pytest.raises(UnknownNameError, match="unknown floating body 'thigh'; available: pelvis"):
        model(q, root_poses={"thigh": measured})
    offset = torch.tensor([[0, 0.1, 0]] * 2, dtype=torch.float64)
    torch.testing.assert_close(out["thigh"][:, :3, 3] - measured[:, :3, 3], offset)


@pytest.mark.parametrize(
    "frames, match",
    [
        ([FrameSpec("a", None), FrameSpec("a", None)], "duplicate body name 'a'"),
        ([FrameSpec("a", None), FrameSpec("b", "zz")], "parent 'zz' does not exist"),
        (
            [
                FrameSpec("a", None, joints=[JointSpec("j", "revolute")]),
                FrameSpec("b", "a", joints=[JointSpec("j", "revolute")]),
            ],
            "duplicate joint name 'j'",
        ),
        (
            [
                FrameSpec("a", None, joints=[JointSpec("j", "revolute")]),
                FrameSpec("b", "a", joints=[JointSpec("f", "free")]),
            ],
            "must be the only joint of a body that is fixed to the world",
        ),
        (
            [FrameSpec("a", None, joints=[JointSpec("j", "revolute", mimic=MimicSpec("nope"))])],
            "follows 'nope', which is not a one-DOF joint",
        ),
        (
            [
                FrameSpec("a", None, joints=[JointSpec("j", "revolute")]),
                FrameSpec("b", "a", joints=[JointSpec("k", "ball", mimic=MimicSpec("j"))]),
            ],
            r"mimic joint 'k' \(ball, 3 DOF\) cannot follow 'j'",
        ),
    ],
)
def test_bad_trees_raise_structure_errors(frames, match):
    with pytest.raises(ModelStructureError, match=match):
        KinematicModel(ModelSpec("bad", frames, source="bad.xml"))


def test_unknown_joint_type_lists_known_types():
    spec = ModelSpec(
        "bad", [FrameSpec("a", None, joints=[JointSpec("j", "hinje")])], source="bad.xml"
    )
    with pytest.raises(
        UnknownNameError,
        match=r"bad.xml: <joint name='j'>: unknown joint type 'hinje'; "
        r"available: ball, fixed, free, prismatic, revolute",
    ):
        KinematicModel(spec)


def test_to_spec_reflects_learned_geometry():
    model = KinematicModel(_chain_spec())
    with torch.no_grad():
        model.joint("j1").point.add_(torch.tensor([0.0, 0.5, 0.0], dtype=torch.float64))
        model.joint("j3").axis_raw.copy_(torch.tensor([0.0, 0.0, 2.0], dtype=torch.float64))
    spec = model.to_spec()
    np.testing.assert_allclose(spec.frame("upper").joints[0].pos, [0.01, 0.5, 0])
    np.testing.assert_allclose(spec.frame("lower").joints[0].axis, [0, 0, 1])
    assert spec.frame("tip").joints[0].mimic == MimicSpec("j1", 2.0, 0.1)
    rebuilt = KinematicModel(spec)
    q = torch.randn(3, model.n_dof, dtype=torch.float64)
    torch.testing.assert_close(rebuilt(q)["marker"], model(q)["marker"].detach())


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    model = KinematicModel(_chain_spec())
    q = torch.randn(64, model.n_dof, dtype=torch.float64)
    expected = model(q)["marker"]
    gpu = KinematicModel(_chain_spec()).to("cuda")
    out = gpu(q.cuda())["marker"]
    assert out.device.type == "cuda"
    torch.testing.assert_close(out.cpu(), expected.detach())
    out.sum().backward()
    assert all(p.grad is not None for p in gpu.parameter_groups()["axes"])
