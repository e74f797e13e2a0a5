"""Joint geometry in the measured frames: frames chosen, values, gauge freedom removed."""

from __future__ import annotations

import numpy as np
import torch

import kinid
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.version import versions

from .conftest import REPO


def test_frames_around_each_joint_of_the_knee_with_untracked_intermediates():
    model = kinid.load_robot(REPO / "models" / "knee_3dof.xml")
    joints = joint_geometry(model, {"femur": "femur", "tibia": "tibia"})
    assert list(joints) == model.joint_names
    for entry in joints.values():
        assert entry["parent_frame"] == "femur" and entry["child_frame"] == "tibia"
        assert np.isclose(np.linalg.norm(entry["axis_in_parent"]), 1.0)


def test_values_match_forward_kinematics_at_zero():
    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    entry = joint_geometry(model, {"femur": "femur", "tibia": "tibia"})["knee_flexion"]
    joint = model.joint("knee_flexion")
    with torch.no_grad():
        tibia = model(torch.zeros(1), frames=["tibia"])["tibia"].numpy()
    # URDF: the joint acts in the tibia's frame at q = 0; axis through its origin
    assert np.allclose(entry["axis_in_child"], joint.axis.detach().numpy())
    assert np.allclose(entry["point_in_child"], 0.0, atol=1e-12)
    assert np.allclose(entry["axis_in_parent"], tibia[:3, :3] @ joint.axis.detach().numpy())
    assert np.allclose(entry["point_in_parent"], tibia[:3, 3])


def test_sliding_the_point_along_the_axis_does_not_change_the_report():
    model = kinid.load_robot(REPO / "models" / "hand.xml")
    tracked = {name: name for name in ("ZF_MCP", "ZF_PIP2", "ZF_PIP1", "ZF_DIP")}
    before = joint_geometry(model, tracked)
    for name in ("ZF_MCP_to_ZF_PIP2", "ZF_PIP2_to_ZF_PIP1"):
        joint = model.joint(name)
        with torch.no_grad():
            joint.point.add_(0.07 * joint.axis)
    after = joint_geometry(model, tracked)
    for name, entry in before.items():
        for key in ("point_in_parent", "point_in_child", "axis_in_parent"):
            if entry[key] is not None:
                assert np.allclose(entry[key], after[name][key], atol=1e-12), (name, key)


def test_tracker_frames_and_branching():
    model = kinid.load_robot(REPO / "models" / "hand.xml")
    tracker = model.add_tracker("ZF_DIP", pos=[0.01, 0.0, 0.0])
    tracked = {"ZF_MCP": "ZF_MCP", "ZF_DIP": tracker, "DAU_DIP": "DAU_DIP"}
    joints = joint_geometry(model, tracked)
    # between ZF_MCP and ZF_DIP: the nearest tracked body below the PIP2 joint is ZF_DIP
    assert joints["ZF_MCP_to_ZF_PIP2"]["child_frame"] == "ZF_DIP"
    entry = joints["ZF_PIP1_to_ZF_DIP"]
    plain = joint_geometry(
        kinid.load_robot(REPO / "models" / "hand.xml"), {"ZF_MCP": "ZF_MCP", "ZF_DIP": "ZF_DIP"}
    )["ZF_PIP1_to_ZF_DIP"]
    # the tracker sits 1 cm along x of ZF_DIP: same line, expressed in the shifted frame
    assert np.allclose(entry["axis_in_child"], plain["axis_in_child"])
    in_body = np.array(entry["point_in_child"]) + [0.01, 0.0, 0.0]
    axis = np.array(plain["axis_in_child"])
    offset = in_body - np.array(plain["point_in_child"])
    assert np.linalg.norm(offset - (offset @ axis) * axis) < 1e-12
    # the reported point is the line's point closest to the child frame's origin
    assert abs(np.dot(entry["point_in_child"], entry["axis_in_child"])) < 1e-12


def test_versions_name_the_libraries():
    info = versions()
    assert info["torch"].split("+")[0] == torch.__version__.split("+")[0]
    assert {"python", "kinid", "numpy", "mujoco", "pytorch-kinematics"} <= set(info)
