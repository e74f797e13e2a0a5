"""Multi-DOF joints as reports show them: every line, its kind, and a point that is a gauge.

A third-party planar joint (``tests/planar_joint.py``: two slides and a rotation whose point
trades with the slides) and the universal joint of ``tests/universal_joint.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import kinid
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.identify.uncertainty.standard_errors import joint_std
from kinid.model.joint_type import POINT_ALONG_AXIS, POINT_FIXED, POINT_IN_PLANE, JointLine
from kinid.tools.evaluate import compare_joints, rows, summary
from kinid.tools.summary import summary_lines

from . import planar_joint, universal_joint
from .test_joint_contract import ARM_URDF

TABLE_URDF = """<robot name="table">
  <link name="table"/>
  <link name="puck"/>
  <joint name="slide" type="planar">
    <parent link="table"/><child link="puck"/>
    <origin xyz="0.1 0.2 0.05" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/>
  </joint>
</robot>
"""
TRACKED = {"table": "table", "puck": "puck"}


@pytest.fixture
def table(register_plugin, tmp_path):
    register_plugin(planar_joint, name="kinid-planar")
    path = tmp_path / "table.urdf"
    path.write_text(TABLE_URDF)
    return kinid.load_robot(path)


@pytest.fixture
def arm(register_plugin, tmp_path):
    register_plugin(universal_joint, name="universal")
    path = tmp_path / "arm.urdf"
    path.write_text(ARM_URDF)
    return kinid.load_robot(path)


def test_a_line_point_gauge_follows_slides_and_refuses_what_it_does_not_know():
    axis, point = [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]
    assert JointLine(axis, point).point_gauge == POINT_FIXED
    assert JointLine(axis, point, slides=True).point_gauge == POINT_ALONG_AXIS
    plane = JointLine(axis, point, point_gauge=POINT_IN_PLANE)
    assert plane.slides and plane.point_gauge == "plane"
    assert not JointLine(axis, point, point_gauge=POINT_FIXED, slides=True).slides
    with pytest.raises(ValueError, match=r"'surface' is not one of: fixed, line, plane"):
        JointLine(axis, point, point_gauge="surface")
    with pytest.raises(ValueError, match="needs an axis"):
        JointLine(None, point, point_gauge=POINT_IN_PLANE)


@settings(max_examples=25, deadline=None)
@given(
    q=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    move=st.lists(st.floats(-0.2, 0.2), min_size=2, max_size=2),
)
def test_the_planar_rotation_point_is_a_gauge_in_the_plane(q, move):
    """Moving the point in the plane is undone by the slides, frame by frame."""
    spec = kinid.JointSpec("p", "planar", axis=np.array([0.0, 0.0, 1.0]), pos=np.zeros(3))
    joint = planar_joint.PlanarJoint(spec).double()
    moved = planar_joint.PlanarJoint(spec).double()
    u, v, _ = (a.detach().numpy() for a in joint._frame())
    delta = move[0] * u + move[1] * v
    with torch.no_grad():
        moved.centre.add_(torch.tensor(delta))
    q = torch.tensor([q], dtype=torch.float64)
    rot, shift = moved.transform(q)
    # the same rotation; the translation differs by (I - R) delta, in the plane
    taken_up = (np.eye(3) - rot[0].detach().numpy()) @ delta
    q_back = q.clone()
    q_back[0, 0] += float(taken_up @ u)
    q_back[0, 1] += float(taken_up @ v)
    rot_b, shift_b = joint.transform(q_back)
    torch.testing.assert_close(rot, rot_b)
    torch.testing.assert_close(shift, shift_b)


def test_the_report_gives_every_line_its_kind_and_no_point_where_it_is_a_gauge(table):
    entry = joint_geometry(table, TRACKED)["slide"]
    assert entry["line_kinds"] == ["translation", "translation", "rotation"]
    assert entry["point_gauges"] == ["plane", "plane", "plane"]
    assert entry["direction_gauges"] == [True, True, False]
    for side in ("parent", "child"):
        assert len(entry[f"axes_in_{side}"]) == 3
        assert entry[f"points_in_{side}"] == [None, None, None]
    np.testing.assert_allclose(entry["axes_in_parent"][2], [0.0, 0.0, 1.0], atol=1e-12)
    axes = np.array(entry["axes_in_parent"])
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)  # slides ⟂ each other, normal


def test_a_hinge_keeps_its_reported_point_and_gauge_fields(arm):
    entry = joint_geometry(arm, {"upper": "upper", "hand": "hand"})["elbow"]
    assert entry["line_kinds"] == ["rotation"] and entry["point_gauges"] == ["line"]
    assert entry["direction_gauges"] == [False] and entry["points_in_parent"][0] is not None


def test_standard_errors_leave_the_gauges_out_and_keep_every_list_aligned(table):
    params = [p for p in table.parameters() if p.requires_grad]
    size = sum(p.numel() for p in params)
    std = joint_std(table, params, 1e-8 * torch.eye(size, dtype=torch.float64), TRACKED)["slide"]
    for side in ("parent", "child"):
        axes = std[f"axes_in_{side}_deg"]
        assert len(axes) == 3 and axes[:2] == [None, None] and 0 < axes[2] < math.inf
        assert f"points_in_{side}_mm" not in std  # every point of a planar joint is a gauge


def test_the_terminal_summary_prints_every_line_of_a_multi_dof_joint(table, arm):
    report = {
        "metrics": {"val_mse": 1e-6, "train_mse": 1e-6},
        "training": {"stop_reason": "epochs"},
        "joints": {
            **joint_geometry(table, TRACKED),
            **joint_geometry(arm, {"upper": "upper", "hand": "hand"}),
        },
    }
    lines = summary_lines(report, 1.0, Path("run"), [])
    start = lines.index("  slide (planar): 3 lines, from the parent outwards")
    slide = lines[start + 1 : start + 4]
    assert [row.split()[:2] for row in slide] == [
        ["[0]", "translation"],
        ["[1]", "translation"],
        ["[2]", "rotation"],
    ]
    assert "direction" in slide[0] and "(a gauge)" in slide[0] and "point" not in slide[0]
    assert "point: a gauge in the plane" in slide[2]
    assert "in table:" in slide[2] and "in puck:" in slide[2] and "(lines 0-1 at 0)" in slide[2]
    wrist = lines.index("  wrist (universal): 2 lines, from the parent outwards")
    first, second = lines[wrist + 1], lines[wrist + 2]
    assert first.startswith("    [0] rotation  in upper: axis") and "(line 1 at 0)" in first
    assert second.startswith("    [1] rotation  in upper: axis") and "(line 0 at 0)" in second
    assert any(row.startswith("  elbow (revolute)  |  in upper: axis") for row in lines)


def test_evaluate_compares_only_the_normal_of_a_planar_joint(table):
    truth = {"joints": joint_geometry(table, TRACKED)}
    with torch.no_grad():
        table.joint("slide").normal.copy_(torch.tensor([0.0, math.sin(0.01), math.cos(0.01)]))
    found = {"joints": joint_geometry(table, TRACKED)}
    errors = compare_joints(found, truth)
    child, parent = errors["slide"]["child"], errors["slide"]["parent"]
    assert child["lines"][0]["line"] == 2 and child["line_mm"] is None
    assert child["axis_deg"] == pytest.approx(math.degrees(0.01), rel=1e-6)
    assert parent["lines"][0]["line"] == 0 and parent["axis_deg"] is parent["line_mm"] is None
    assert [row[3:] for row in rows(errors)] == [(None, None), (child["axis_deg"], None)]
    total = summary(errors)
    assert total["entries"] == 2 and total["max_line_mm"] is None
    assert total["max_axis_deg"] == pytest.approx(math.degrees(0.01), rel=1e-6)


@pytest.mark.slow
def test_a_planar_joint_is_identified_well_determined_with_its_gauges_named(table, tmp_path):
    """The whole pipeline on the planar plugin: the normal comes back, no false verdict."""
    true = table
    recording, truth, _ = kinid.simulate(true, 2000, seed=2)
    start = kinid.load_robot(tmp_path / "table.urdf")
    with torch.no_grad():
        start.joint("slide").normal.copy_(torch.tensor([0.05, -0.03, 1.0]))
        start.joint("slide").centre.add_(torch.tensor([0.01, 0.02, 0.0]))
    from kinid.identify.learning.training import TrainSettings
    from kinid.identify.run import IdentifyConfig, identify

    run = identify(start, recording, IdentifyConfig(seed=0, train=TrainSettings(epochs=10)))
    entry = run.report["joints"]["slide"]
    assert entry["identifiability"] == "well determined"
    assert entry["std"]["axes_in_child_deg"][:2] == [None, None]
    assert 0 < entry["std"]["axes_in_child_deg"][2] < 0.1
    errors = summary(compare_joints(run.report, truth))
    assert errors["entries"] == 2 and errors["max_axis_deg"] < 0.1
    assert errors["max_line_mm"] is None  # nothing of a planar joint's has a comparable line
