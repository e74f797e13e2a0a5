"""What the view draws of a model: MJCF ``<default>`` classes, xacro, missing meshes, axes.png."""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys
import urllib.request

import numpy as np
import pytest

import kinid
from kinid.tools.plotting import axes_figure_data
from kinid.view.report import model_page
from kinid.view.visuals import read_visuals

from .conftest import REPO

TETRA = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
CLASSES_MJCF = """<mujoco model="classes">
  <compiler meshdir="meshes" discardvisual="true"/>
  <default>
    <default class="bone"><geom type="capsule" size="0.01" rgba="0 1 0 1"/></default>
    <default class="skin">
      <geom type="mesh" mesh="tet" contype="0" conaffinity="0" group="2" pos="0 0 0.1"/>
    </default>
    <default class="collision"><geom group="3"/></default>
  </default>
  <asset>
    <mesh name="tet" file="tet.obj" scale="0.1 0.1 0.1"/>
    <mesh name="gone" file="gone.stl"/>
    <material name="red" rgba="1 0 0 1"/>
  </asset>
  <worldbody>
    <body name="thigh" childclass="bone">
      <joint name="hip" type="hinge" axis="0 1 0"/>
      <geom size="0.02 0.05"/>
      <geom class="skin"/>
      <geom class="collision" type="box" size="1 1 1"/>
      <body pos="0 0 -0.4">
        <joint name="knee" type="hinge" axis="0 1 0"/>
        <geom type="mesh" mesh="gone"/>
        <geom class="main" type="ellipsoid" size="0.01 0.02 0.03" material="red"/>
        <geom type="cylinder" fromto="0 0 0 0 0 -0.2" size="0.015"/>
        <geom size="0.005 0.02"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _scene_of(page: str) -> dict:
    match = re.search(
        r'<script id="kinid-scene" type="application/json">(.*?)</script>', page, re.S
    )
    assert match
    return json.loads(match.group(1))


def test_mjcf_geoms_take_their_default_classes_as_mujoco_does(tmp_path) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tet.obj").write_text(TETRA)
    path = tmp_path / "classes.xml"
    path.write_text(CLASSES_MJCF)
    drawn = read_visuals(path)
    by_type = {(v["body"], v["type"]): v for v in drawn["visuals"]}
    assert drawn["visual_notes"] == []  # MuJoCo compiled it
    assert sorted(by_type) == [
        ("body_2", "capsule"),  # the unnamed body (kinid's name, MuJoCo's id): the childclass
        ("body_2", "cylinder"),
        ("body_2", "ellipsoid"),
        ("thigh", "capsule"),  # the childclass's type, not MJCF's default sphere
        ("thigh", "mesh"),  # class="skin" gives the mesh; discardvisual is undone
    ]  # the group-3 collision box is hidden, as in MuJoCo's viewer
    capsule = by_type["thigh", "capsule"]
    assert capsule["size"] == pytest.approx([0.02, 0.05])
    assert capsule["rgba"] == [0.0, 1.0, 0.0, 1.0]
    assert by_type["body_2", "capsule"]["size"] == pytest.approx([0.005, 0.02])
    cylinder = by_type["body_2", "cylinder"]  # childclass inherited below, fromto resolved
    assert cylinder["size"] == pytest.approx([0.015, 0.1])
    assert cylinder["pose"][3::4] == pytest.approx([0, 0, -0.1])
    assert by_type["body_2", "ellipsoid"]["rgba"] == [1.0, 0.0, 0.0, 1.0]  # the material's
    vertices = np.frombuffer(base64.b64decode(drawn["meshes"][0]["positions"]), "<f4")
    mesh_pose = np.asarray(by_type["thigh", "mesh"]["pose"]).reshape(3, 4)
    placed = vertices.reshape(-1, 3) @ mesh_pose[:, :3].T + mesh_pose[:, 3]
    expected = 0.1 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) + [0, 0, 0.1]
    assert np.sort(placed, 0) == pytest.approx(np.sort(expected, 0), abs=1e-6)  # scale, pos
    assert drawn["missing_meshes"] == ["gone.stl (not found)"]
    page = model_page(path)
    assert "meshes not found or unreadable, drawn as frames: gone.stl (not found)" in page
    assert {b["name"] for b in _scene_of(page)["bodies"]} >= {"thigh", "body_2"}


XACRO = """<?xml version="1.0"?>
<robot name="two" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="prefix" default=""/>
  <xacro:property name="p" value="$(arg prefix)"/>
  <xacro:macro name="segment" params="name parent length">
    <link name="${p}${name}">
      <visual><origin xyz="0 0 ${length / 2}"/>
        <geometry><mesh filename="package://two_description/meshes/tet.obj"/></geometry></visual>
      <visual><geometry><box size="0.02 0.02 ${length}"/></geometry></visual>
    </link>
    <joint name="${p}${name}_joint" type="revolute">
      <parent link="${parent}"/><child link="${p}${name}"/>
      <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/>
    </joint>
  </xacro:macro>
  <link name="${p}base"/>
  <xacro:segment name="upper" parent="${p}base" length="0.3"/>
  <xacro:segment name="lower" parent="${p}upper" length="0.2"/>
</robot>
"""


def test_a_xacro_model_draws_the_visuals_it_expands_to(tmp_path) -> None:
    package = tmp_path / "two_description"
    (package / "meshes").mkdir(parents=True)
    (package / "urdf").mkdir()
    (package / "package.xml").write_text("<package><name>two_description</name></package>")
    (package / "meshes" / "tet.obj").write_text(TETRA)
    path = package / "urdf" / "two.urdf.xacro"
    path.write_text(XACRO)
    drawn = read_visuals(path, xacro_args={"prefix": "left_"})
    assert [(v["body"], v["type"]) for v in drawn["visuals"]] == [
        ("left_upper", "mesh"), ("left_upper", "box"), ("left_lower", "mesh"), ("left_lower", "box")
    ]  # fmt: skip
    assert drawn["visuals"][3]["size"] == pytest.approx([0.01, 0.01, 0.1])  # ${length} computed
    assert drawn["missing_meshes"] == [] and len(drawn["meshes"]) == 1  # package:// found
    scene = _scene_of(model_page(path))  # kinid view MODEL.xacro: the arguments' defaults
    assert {v["body"] for v in scene["visuals"]} == {"upper", "lower"}
    assert set(scene["missing_meshes"]) == set()


def test_kinid_view_expands_a_xacro_with_its_arguments_and_packages(tmp_path) -> None:
    package = tmp_path / "elsewhere" / "two_description"  # not beside the model: --package
    (package / "meshes").mkdir(parents=True)
    (package / "meshes" / "tet.obj").write_text(TETRA)
    path = tmp_path / "two.urdf.xacro"
    path.write_text(XACRO)
    process = subprocess.Popen(
        [sys.executable, "-m", "kinid", "view", str(path), "--no-open",
         "--xacro-arg", "prefix:=left_", "--package", f"two_description={package}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        url = process.stdout.readline().split()[2]
        with urllib.request.urlopen(url, timeout=60) as response:
            scene = _scene_of(response.read().decode("utf-8"))
    finally:
        process.terminate()
        process.wait(10)
        process.stdout.close()
        process.stderr.close()
    assert {v["body"] for v in scene["visuals"]} == {"left_upper", "left_lower"}
    assert scene["missing_meshes"] == [] and len(scene["meshes"]) == 1


def test_missing_urdf_meshes_are_named_and_the_body_drawn_as_a_frame(tmp_path) -> None:
    path = tmp_path / "r.urdf"
    path.write_text(
        '<robot name="r"><link name="base"><visual><geometry>'
        '<mesh filename="package://nowhere/base.stl"/></geometry></visual></link></robot>'
    )
    page = model_page(path)
    scene = _scene_of(page)
    assert scene["missing_meshes"] == ["package://nowhere/base.stl (not found)"]
    assert scene["visuals"] == [] and [b["name"] for b in scene["bodies"]] == ["base"]
    assert "drawn as frames: package://nowhere/base.stl (not found)" in page


def test_axes_png_gets_the_verdict_colours_and_the_uncertainty() -> None:
    knee = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    joints = {
        "knee_flexion": {
            "identifiability": "poorly determined: it moves only 2° in the data",
            "std": {"axes_in_parent_deg": [20.0], "points_in_parent_mm": [float("inf")]},
        }
    }
    data = axes_figure_data(knee, knee, joints=joints)
    (line,) = data["lines"]
    assert line["class"] == "poorly" and line["axis_std_deg"] == 20.0
    assert data["uncertainty_scale"] == 1  # a 20° cone is visible as it is
    joints["knee_flexion"]["std"]["axes_in_parent_deg"] = [0.5]
    assert axes_figure_data(knee, knee, joints=joints)["uncertainty_scale"] == 100
    joints["knee_flexion"]["std"]["axes_in_parent_deg"] = [0.001]
    assert axes_figure_data(knee, knee, joints=joints)["uncertainty_scale"] == 1000
    assert axes_figure_data(knee, knee)["lines"][0]["class"] == "unknown"


FAR_TRACKER_URDF = """<robot name="far">
  <link name="femur"/><link name="tibia"/><link name="tibia__tracker"/>
  <joint name="knee" type="revolute"><parent link="femur"/><child link="tibia"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="tibia__tracker_fixed" type="fixed"><parent link="tibia"/>
    <child link="tibia__tracker"/><origin xyz="0.05 0.4 -0.3"/></joint>
</robot>
"""


def test_axes_png_draws_each_line_beside_the_trackers_it_moves(tmp_path) -> None:
    """A start whose frames are far from the data: the tracker is drawn, linked to its body,
    and the line's piece is the one nearest it (where along the line is a gauge), in view."""
    path = tmp_path / "far.urdf"
    path.write_text(FAR_TRACKER_URDF)
    model = kinid.load_robot(path)
    data = axes_figure_data(model, model)
    assert data["trackers"] == [([0.0, 0.0, 0.0], [0.05, 0.4, -0.3])]
    (a, b) = data["axes"]["identified"][0]
    middle = (np.asarray(a) + np.asarray(b)) / 2
    np.testing.assert_allclose(middle, [0.0, 0.4, 0.0], atol=1e-12)  # the tracker's foot
    for pair in [*data["axes"]["initial"], *data["axes"]["identified"], *data["trackers"]]:
        for end in pair:
            assert all(low <= x <= high for x, (low, high) in zip(end, data["limits"], strict=True))
