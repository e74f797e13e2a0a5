"""The example models in ``models/``: they load, have the documented coordinates, and their forward
kinematics equals MuJoCo's (MJCF) or yourdfpy's (URDF) in float64."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import kinid

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"

HAND_JOINTS = [
    "ZF_MCP_to_DAU_CMC",
    "DAU_CMC_to_DAU_MCP",
    "DAU_MCP_to_DAU_PIP",
    "DAU_PIP_to_DAU_DIP",
    "ZF_MCP_to_ZF_PIP2",
    "ZF_PIP2_to_ZF_PIP1",
    "ZF_PIP1_to_ZF_DIP",
]
HAND_BODIES = [
    "ZF_MCP",
    "DAU_CMC",
    "DAU_MCP",
    "DAU_PIP",
    "DAU_DIP",
    "DAU_TIP",
    "ZF_PIP2",
    "ZF_PIP1",
    "ZF_DIP",
    "ZF_TIP",
]
ARM6_LINKS = ["base_link", "link1", "link2", "link3", "link4", "link5", "link6", "flange"]
ARM7_LINKS = ["base_link", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "flange"]

MODELS: dict[str, tuple[list[str], list[str]]] = {
    # file: (q column names, frames that must exist)
    "finger_4dof.urdf": (
        ["mcp_abduction", "mcp_flexion", "pip", "dip"],
        ["metacarpal", "mcp_abduction_link", "proximal", "middle", "distal"],
    ),
    "hand.urdf": (HAND_JOINTS, HAND_BODIES),
    "hand.xml": (HAND_JOINTS, HAND_BODIES),
    "knee_1dof.urdf": (["knee_flexion"], ["femur", "tibia"]),
    "knee_2dof.xml": (["knee_flexion", "knee_rotation"], ["femur", "knee_link", "tibia"]),
    "knee_3dof.xml": (
        ["knee_flexion", "knee_varus", "knee_rotation"],
        ["femur", "knee_flexion_link", "knee_varus_link", "tibia"],
    ),
    "arm_6dof.urdf": ([f"joint{i}" for i in range(1, 7)], ARM6_LINKS),
    "arm_7dof.urdf": ([f"joint{i}" for i in range(1, 8)], ARM7_LINKS),
}
"""Every file in models/, with its documented q columns (in order) and frames."""

URDF_FILES = sorted(name for name in MODELS if name.endswith(".urdf"))
MJCF_FILES = sorted(name for name in MODELS if name.endswith(".xml"))
TOL = 1e-9


def _random_q(model: kinid.KinematicModel, n: int, seed: int) -> torch.Tensor:
    """``(n, n_dof)`` configurations inside the joint limits (±π where unlimited)."""
    limits = model.joint_ranges()
    limits = torch.where(torch.isfinite(limits), limits, torch.sign(limits) * torch.pi)
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(n, model.n_dof, generator=gen, dtype=torch.float64)
    return limits[:, 0] + u * (limits[:, 1] - limits[:, 0])


def test_every_model_file_is_documented():
    files = sorted(p.name for p in MODELS_DIR.iterdir() if p.suffix in (".urdf", ".xml", ".mjcf"))
    assert files == sorted(MODELS)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_model_file_starts_with_a_comment(name):
    text = (MODELS_DIR / name).read_text()
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if lines[0].startswith("<?xml"):
        lines = lines[1:]
    assert lines[0].startswith("<!--") and len(lines[0]) > 20


@pytest.mark.parametrize("name", sorted(MODELS))
def test_model_loads_with_documented_coordinates(name):
    model = kinid.load_robot(MODELS_DIR / name)
    joints, frames = MODELS[name]
    assert model.joint_names == joints
    assert model.n_dof == len(joints)
    assert set(frames) <= set(model.frame_names)
    ranges = model.joint_ranges()
    assert torch.isfinite(ranges).all(), "every example joint is limited"
    assert (ranges[:, 0] < ranges[:, 1]).all()
    poses = model.forward(_random_q(model, 4, seed=0))
    assert all(pose.shape == (4, 4, 4) for pose in poses.values())


@pytest.mark.parametrize("name", MJCF_FILES)
def test_mjcf_model_matches_mujoco(name):
    mujoco = pytest.importorskip("mujoco")
    path = MODELS_DIR / name
    mj_model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(mj_model)
    model = kinid.load_robot(path)
    assert mj_model.njnt == model.n_dof
    columns = [mj_model.jnt_qposadr[mj_model.joint(joint).id] for joint in model.joint_names]
    ids = [mj_model.joint(joint).id for joint in model.joint_names]
    np.testing.assert_allclose(model.joint_ranges().numpy(), mj_model.jnt_range[ids], atol=1e-12)
    q = _random_q(model, 16, seed=1)
    poses = model.forward(q)
    bodies = [mj_model.body(i).name for i in range(1, mj_model.nbody)]
    for row in range(q.shape[0]):
        data.qpos[:] = mj_model.qpos0
        data.qpos[columns] = q[row].numpy()
        mujoco.mj_kinematics(mj_model, data)
        for body in bodies:
            pose = poses[body][row].detach().numpy()
            np.testing.assert_allclose(pose[:3, 3], data.body(body).xpos, atol=TOL, err_msg=body)
            np.testing.assert_allclose(
                pose[:3, :3], data.body(body).xmat.reshape(3, 3), atol=TOL, err_msg=body
            )


@pytest.mark.parametrize("name", URDF_FILES)
def test_urdf_model_matches_yourdfpy(name):
    yourdfpy = pytest.importorskip("yourdfpy")
    path = MODELS_DIR / name
    urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False)
    model = kinid.load_robot(path)
    assert sorted(urdf.actuated_joint_names) == sorted(model.joint_names)
    order = [model.joint_names.index(joint) for joint in urdf.actuated_joint_names]
    for joint in model.joint_names:
        limit = urdf.joint_map[joint].limit
        np.testing.assert_allclose(
            model.joint_ranges()[model.joint_names.index(joint)].numpy(), [limit.lower, limit.upper]
        )
    q = _random_q(model, 8, seed=2)
    poses = model.forward(q)
    root = urdf.base_link
    for row in range(q.shape[0]):
        urdf.update_cfg(q[row, order].numpy())
        for link in urdf.link_map:
            expected = urdf.get_transform(link, root)
            pose = poses[link][row].detach().numpy()
            np.testing.assert_allclose(pose, expected, atol=TOL, err_msg=link)


def test_hand_urdf_and_mjcf_are_the_same_hand():
    urdf = kinid.load_robot(MODELS_DIR / "hand.urdf")
    mjcf = kinid.load_robot(MODELS_DIR / "hand.xml")
    q = _random_q(urdf, 32, seed=3)
    a, b = urdf.forward(q), mjcf.forward(q)
    for body in HAND_BODIES:
        torch.testing.assert_close(a[body], b[body], atol=TOL, rtol=0)


def test_knees_share_their_flexion_geometry():
    """At zero rotation (and varus), the 2- and 3-DOF knees put the tibia where flexion puts it."""
    knee2 = kinid.load_robot(MODELS_DIR / "knee_2dof.xml")
    knee3 = kinid.load_robot(MODELS_DIR / "knee_3dof.xml")
    flexion = torch.linspace(0.0, 2.0, 5, dtype=torch.float64)
    zeros = torch.zeros_like(flexion)
    p2 = knee2.forward(torch.stack([flexion, zeros], -1))["knee_link"]
    p3 = knee3.forward(torch.stack([flexion, zeros, zeros], -1))["knee_flexion_link"]
    torch.testing.assert_close(p2, p3, atol=TOL, rtol=0)
    femur = knee2.forward(torch.zeros(2, dtype=torch.float64))["femur"]
    femur_length = torch.linalg.vector_norm(p2[0, :3, 3] - femur[:3, 3]).detach()
    assert 0.40 < float(femur_length) < 0.45


def test_arm_reaches_are_plausible():
    for name, low, high in (("arm_6dof.urdf", 1.2, 1.8), ("arm_7dof.urdf", 1.0, 1.4)):
        model = kinid.load_robot(MODELS_DIR / name)
        flange = model.forward(torch.zeros(model.n_dof, dtype=torch.float64))["flange"].detach()
        assert low < float(torch.linalg.vector_norm(flange[:3, 3])) < high, name
