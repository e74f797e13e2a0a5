"""The MJCF reader against MuJoCo's own ``mj_kinematics``, and its errors on bad input."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from lxml import etree

import kinid
from kinid.errors import ModelFileError, ModelStructureError, UnknownNameError
from kinid.geometry import np_quat_to_matrix
from kinid.model.formats.mjcf_reader import read_mjcf

MODELS = Path(__file__).parent / "models" / "mjcf"
HAND = Path(__file__).parents[1] / ".." / "shared" / "data" / "hand_testbench" / "hand_init.xml"
FIXTURES = ["degree_features.xml", "radian_free.xml"]
TOL = 1e-9


# --- comparing with MuJoCo -------------------------------------------------------------------


def _name(model: mujoco.MjModel, kind: str, index: int) -> str:
    """kinid's name of a MuJoCo object (derived as ``<kind>_<id>`` when unnamed)."""
    name = getattr(model, kind)(index).name
    return name or f"{kind}_{index}"


def _rotvec_quat(r: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(r)
    if angle < 1e-15:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * r / angle])


def _random_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    quat = rng.normal(size=4)
    return rng.normal(scale=0.5, size=3), quat / np.linalg.norm(quat)


def _qpos(robot, spec, mj: mujoco.MjModel, q: np.ndarray, free_poses: dict) -> np.ndarray:
    """MuJoCo's qpos for kinid's coordinates ``q`` and free-body poses."""
    columns = {name: i for i, name in enumerate(robot.joint_names)}
    specs = {j.name: j for _, j in spec.joints()}
    qpos = mj.qpos0.copy()
    for j in range(mj.njnt):
        name, adr, kind = _name(mj, "joint", j), mj.jnt_qposadr[j], mj.jnt_type[j]
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            body = _name(mj, "body", mj.jnt_bodyid[j])
            if body in free_poses:
                qpos[adr : adr + 3], qpos[adr + 3 : adr + 7] = free_poses[body]
        elif kind == mujoco.mjtJoint.mjJNT_BALL:
            cols = [columns[name + s] for s in (".rx", ".ry", ".rz")]
            qpos[adr : adr + 4] = _rotvec_quat(q[cols])
        elif name in columns:
            qpos[adr] = q[columns[name]]
        else:
            mimic = specs[name].mimic
            qpos[adr] = mimic.multiplier * q[columns[mimic.leader]] + mimic.offset
    return qpos


def _compare(path: Path, n: int = 20, seed: int = 0, free: bool = True) -> None:
    """kinid's forward kinematics equals mj_kinematics on ``n`` random configurations."""
    mj = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(mj)
    robot = kinid.load_robot(path)
    spec = read_mjcf(path)
    bodies = [_name(mj, "body", b) for b in range(1, mj.nbody)]
    sites = [_name(mj, "site", s) for s in range(mj.nsite)]
    assert sorted(robot.frame_names) == sorted(bodies + sites)
    assert all(robot.frame_kind(s) == "site" for s in sites)
    rng = np.random.default_rng(seed)
    q = rng.uniform(-2.0, 2.0, size=(n, robot.n_dof))
    floating = robot.floating_bodies()
    poses = [{b: _random_pose(rng) for b in floating} if free else {} for _ in range(n)]
    root_poses = None
    if free and floating:
        root_poses = {}
        for body in floating:
            mats = np.tile(np.eye(4), (n, 1, 1))
            for k in range(n):
                mats[k, :3, 3] = poses[k][body][0]
                mats[k, :3, :3] = np_quat_to_matrix(poses[k][body][1])
            root_poses[body] = torch.tensor(mats)
    out = robot.forward(torch.tensor(q), root_poses=root_poses)
    worst = 0.0
    for k in range(n):
        data.qpos[:] = _qpos(robot, spec, mj, q[k], poses[k])
        mujoco.mj_kinematics(mj, data)
        for b, name in enumerate(bodies, start=1):
            pose = out[name][k].detach().numpy()
            worst = max(worst, np.abs(pose[:3, 3] - data.xpos[b]).max())
            worst = max(worst, np.abs(pose[:3, :3] - data.xmat[b].reshape(3, 3)).max())
        for s, name in enumerate(sites):
            pose = out[name][k].detach().numpy()
            worst = max(worst, np.abs(pose[:3, 3] - data.site_xpos[s]).max())
            worst = max(worst, np.abs(pose[:3, :3] - data.site_xmat[s].reshape(3, 3)).max())
    assert worst <= TOL, f"{path.name}: max abs error {worst:.3g}"


@pytest.mark.parametrize("fixture", FIXTURES)
def test_forward_matches_mujoco(fixture):
    _compare(MODELS / fixture)


def test_free_bodies_stay_at_file_pose_without_root_poses():
    _compare(MODELS / "radian_free.xml", n=3, free=False)


@pytest.mark.parametrize("seq", ["xyz", "XYZ", "zyx", "ZYX", "xYz", "ZxZ", "yzy"])
def test_eulerseq_variants_match_mujoco(tmp_path, seq):
    shutil.copytree(MODELS, tmp_path / "m")
    for name in FIXTURES:
        path = tmp_path / "m" / name
        path.write_text(re.sub(r'eulerseq="\w+"', f'eulerseq="{seq}"', path.read_text()))
        _compare(path, n=3, seed=len(seq))


def test_radian_fixture_in_degrees_matches_mujoco(tmp_path):
    path = tmp_path / "deg.xml"
    path.write_text((MODELS / "radian_free.xml").read_text().replace('angle="radian" ', ""))
    _compare(path, n=5)


def test_joint_data_matches_mujoco():
    """ref, range/limited, axis and anchor as MuJoCo compiles them (ref/range in radians)."""
    for fixture in FIXTURES:
        mj = mujoco.MjModel.from_xml_path(str(MODELS / fixture))
        joints = {j.name: (f, j) for f, j in read_mjcf(MODELS / fixture).joints()}
        assert len(joints) == mj.njnt
        for j in range(mj.njnt):
            _, spec = joints[_name(mj, "joint", j)]
            kind = mj.jnt_type[j]
            if kind in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                assert spec.ref == pytest.approx(mj.qpos0[mj.jnt_qposadr[j]], abs=1e-12)
                np.testing.assert_allclose(spec.axis, mj.jnt_axis[j], atol=1e-12)
            if kind != mujoco.mjtJoint.mjJNT_FREE:
                np.testing.assert_allclose(spec.pos, mj.jnt_pos[j], atol=1e-12)
                assert (spec.range is not None) == bool(mj.jnt_limited[j])
                if spec.range is not None:
                    np.testing.assert_allclose(spec.range, mj.jnt_range[j], atol=1e-12)
        assert {s.type for _, s in joints.values()} <= {"revolute", "prismatic", "ball", "free"}


def test_degree_features_attributes():
    spec = read_mjcf(MODELS / "degree_features.xml")
    assert spec.name == "degree_features"
    assert spec.source == str(MODELS / "degree_features.xml")
    joints = {j.name: j for _, j in spec.joints()}
    assert joints["base_pitch"].attrs == {"damping": "0.5", "armature": "0.01"}
    assert joints["slide_j"].type == "prismatic" and joints["ball_j"].type == "ball"
    assert joints["joint_3"].attrs["springref"] == repr(10 * np.pi / 180)
    assert [f.name for f in spec.frames][:3] == ["world_site", "site_1", "world_frame_site"]
    assert spec.frame("world_site").parent is None
    assert spec.frame("body_3").parent == "slider" and spec.frame("site_5").parent == "body_3"
    assert [j.name for j in spec.frame("two_joints").joints] == ["tj_a", "tj_b", "tj_c"]
    assert spec.frame("base_site").attrs["mjcf_site"] == {"size": "0.01"}
    names = [f.name for f in spec.frames]
    assert all(names.index(f.parent) < names.index(f.name) for f in spec.frames if f.parent)


def test_geoms_are_kept_in_the_body_frame():
    """Geom poses (frames and defaults applied, fromto transformed) agree with MuJoCo's."""
    for fixture in FIXTURES:
        mj = mujoco.MjModel.from_xml_path(str(MODELS / fixture))
        spec = read_mjcf(MODELS / fixture)
        for b in range(1, mj.nbody):
            frame = spec.frame(_name(mj, "body", b))
            geoms = frame.attrs.get("mjcf_geoms", [])
            ids = [g for g in range(mj.ngeom) if mj.geom_bodyid[g] == b]
            assert len(geoms) == len(ids)
            for attrs, g in zip(geoms, ids, strict=False):
                assert "class" not in attrs and "euler" not in attrs
                if "fromto" in attrs:
                    ends = np.array(attrs["fromto"].split(), dtype=float)
                    mid = (ends[:3] + ends[3:]) / 2
                    np.testing.assert_allclose(mid, mj.geom_pos[g], atol=1e-12)
                    z_axis = np_quat_to_matrix(mj.geom_quat[g])[:, 2]  # MuJoCo: +z towards "from"
                    direction = (ends[:3] - ends[3:]) / np.linalg.norm(ends[:3] - ends[3:])
                    np.testing.assert_allclose(z_axis, direction, atol=1e-12)
                    continue
                np.testing.assert_allclose(
                    np.array(attrs["pos"].split(), float), mj.geom_pos[g], atol=1e-12
                )
                quat = np.array(attrs["quat"].split(), float)
                assert abs(abs(quat @ mj.geom_quat[g]) - 1) < 1e-12
                kind = mujoco.mjtGeom(mj.geom_type[g]).name[len("mjGEOM_") :].lower()
                assert attrs["type"] == kind


def test_mimic_from_joint_equality():
    """MuJoCo's ``qA - refA = c0 + c1 (qB - refB)`` holds for kinid's mimic q."""
    spec = read_mjcf(MODELS / "radian_free.xml")
    mj = mujoco.MjModel.from_xml_path(str(MODELS / "radian_free.xml"))
    joints = {j.name: j for _, j in spec.joints()}
    mimic = joints["h3"].mimic
    assert mimic is not None and mimic.leader == "h1" and joints["s2"].mimic is None
    ref_a, ref_b = (mj.qpos0[mj.jnt_qposadr[mj.joint(n).id]] for n in ("h3", "h1"))
    c0, c1 = mj.eq_data[0][:2]
    for q_b in (-1.0, 0.0, 0.7):
        q_a = mimic.multiplier * q_b + mimic.offset
        assert q_a - ref_a == pytest.approx(c0 + c1 * (q_b - ref_b), abs=1e-12)
    robot = kinid.load_robot(MODELS / "radian_free.xml")
    assert "h3" not in robot.joint_names and "h1" in robot.joint_names


def _with_masses(src: Path, dst: Path) -> None:
    tree = etree.parse(str(src))
    for body in tree.iter("body"):
        body.insert(0, etree.Element("inertial", pos="0 0 0", mass="1", diaginertia="1 1 1"))
    tree.write(str(dst))


@pytest.mark.skipif(not HAND.parent.is_dir(), reason="shared hand_testbench data not present")
def test_kinematic_only_hand_loads_and_matches_mujoco(tmp_path):
    robot = kinid.load_robot(HAND)
    assert robot.n_dof > 0
    with pytest.raises(ValueError):  # MuJoCo itself refuses the massless file
        mujoco.MjModel.from_xml_path(str(HAND))
    massive = tmp_path / "hand_massive.xml"
    _with_masses(HAND, massive)
    _compare(massive)


def test_plugin_joint_type_reads_its_attributes(tmp_path, screw_plugin):
    path = tmp_path / "screw.xml"
    path.write_text(
        '<mujoco><worldbody><body name="b"><joint name="s" type="screw" pitch="0.02"/>'
        "</body></worldbody></mujoco>"
    )
    (joint,) = read_mjcf(path).frame("b").joints
    assert joint.type == "screw" and float(joint.params["pitch"]) == 0.02


# --- bad input ---------------------------------------------------------------------------------

_BODY = '<mujoco>\n<worldbody>\n<body name="b">\n{}\n</body>\n</worldbody>\n</mujoco>\n'
BAD = {
    "malformed": ("<mujoco>\n<worldbody>\n</mujoco>\n", ModelFileError, ["bad.xml:3", "malformed"]),
    "root": ("<robot/>", ModelStructureError, ["bad.xml:1", "<robot>", "<mujoco>"]),
    "short_pos": (
        _BODY.format('<site name="s" pos="1 2"/>'),
        ModelFileError,
        ["bad.xml:4", '<site name="s">', "pos", "3 numbers"],
    ),
    "bad_axis": (
        _BODY.format('<joint name="j" axis="a b c"/>'),
        ModelFileError,
        ["bad.xml:4", '<joint name="j">', "axis"],
    ),
    "zero_axis": (
        _BODY.format('<joint name="j" axis="0 0 0"/>'),
        ModelFileError,
        ["bad.xml:4", '<joint name="j">', "zero length"],
    ),
    "two_orientations": (
        _BODY.format('<body name="c" quat="1 0 0 0" euler="0 0 1"/>'),
        ModelFileError,
        ["bad.xml:4", '<body name="c">', "quat", "euler"],
    ),
    "nested_free": (
        _BODY.format('<body name="c"><freejoint name="f"/></body>'),
        ModelStructureError,
        ["bad.xml:4", '<freejoint name="f">', "top-level"],
    ),
    "free_with_other": (
        _BODY.format('<joint name="f" type="free"/><joint name="h"/>'),
        ModelStructureError,
        ["bad.xml:4", '<joint name="f">', "only joint"],
    ),
    "unknown_class": (
        _BODY.format('<joint name="j" class="nope"/>'),
        ModelStructureError,
        ["bad.xml:4", '<joint name="j">', "'nope'"],
    ),
    "unknown_childclass": (
        _BODY.format('<frame childclass="nope"/>'),
        ModelStructureError,
        ["bad.xml:4", "<frame>", "'nope'"],
    ),
    "duplicate_body": (
        _BODY.format('<body name="b"/>'),
        ModelStructureError,
        ["bad.xml:4", '<body name="b">', "duplicate"],
    ),
    "duplicate_joint": (
        _BODY.format('<joint name="j"/>\n<joint name="j"/>'),
        ModelStructureError,
        ["bad.xml:5", '<joint name="j">', "duplicate"],
    ),
    "replicate": (
        _BODY.format('<replicate count="2" offset="0.1 0 0"><geom size="0.1"/></replicate>'),
        ModelFileError,
        ["bad.xml:4", "<replicate>", "not supported", "expand it first"],
    ),
    "attach": (
        _BODY.format('<attach model="arm" body="base" prefix="a_"/>'),
        ModelFileError,
        ["bad.xml:4", "<attach>", "not supported"],
    ),
    "composite": (
        _BODY.format('<composite type="cable" count="4 1 1"/>'),
        ModelFileError,
        ["bad.xml:4", "<composite>", "not supported"],
    ),
    "flexcomp": (
        _BODY.format('<flexcomp name="f" type="grid" count="2 2 1"/>'),
        ModelFileError,
        ["bad.xml:4", '<flexcomp name="f">', "not supported"],
    ),
    "duplicate_site": (
        _BODY.format('<site name="s"/><site name="s"/>'),
        ModelStructureError,
        ["bad.xml:4", '<site name="s">', "duplicate site name"],
    ),
    "coordinate_global": (
        '<mujoco><compiler coordinate="global"/><worldbody/></mujoco>',
        ModelFileError,
        ["bad.xml:1", "<compiler>", "global coordinates are not supported"],
    ),
    "missing_include": (
        _BODY.format('<include file="nowhere.xml"/>'),
        ModelFileError,
        ["bad.xml:4", '<include file="nowhere.xml">', "not found"],
    ),
    "bad_limits": (
        _BODY.format('<joint name="j" limited="true"/>'),
        ModelFileError,
        ["bad.xml:4", '<joint name="j">', "range"],
    ),
    "bad_eulerseq": (
        '<mujoco>\n<compiler eulerseq="xyw"/>\n<worldbody/>\n</mujoco>',
        ModelFileError,
        ["bad.xml:2", "<compiler>", "eulerseq"],
    ),
    "bad_number": (
        _BODY.format('<joint name="j" ref="1..5"/>'),
        ModelFileError,
        ["bad.xml:4", '<joint name="j">', "ref"],
    ),
    "self_include": (
        _BODY.format('<include file="bad.xml"/>'),
        ModelStructureError,
        ["bad.xml:4", '<include file="bad.xml">', "itself"],
    ),
    "equality_unknown_joint": (
        _BODY.format('<joint name="j"/>').replace(
            "</mujoco>", '<equality><joint joint1="j" joint2="x"/></equality></mujoco>'
        ),
        ModelStructureError,
        ["bad.xml:7", '<joint joint1="j">', "'x'"],
    ),
    "equality_ball": (
        _BODY.format('<joint name="j"/>\n<joint name="k" type="ball"/>').replace(
            "</mujoco>", '<equality><joint joint1="j" joint2="k"/></equality></mujoco>'
        ),
        ModelStructureError,
        ["bad.xml:8", '<joint joint1="j">', "'j' cannot follow 'k'", "one-DOF"],
    ),
    "equality_ball_follower": (
        _BODY.format('<joint name="j"/>\n<joint name="k" type="ball"/>').replace(
            "</mujoco>", '<equality><joint joint1="k" joint2="j"/></equality></mujoco>'
        ),
        ModelStructureError,
        ["bad.xml:8", "'k' cannot follow 'j'", "ball", "one-DOF"],
    ),
    "world_joint": (
        '<mujoco>\n<worldbody>\n<joint name="j"/>\n</worldbody>\n</mujoco>',
        ModelStructureError,
        ["bad.xml:3", '<joint name="j">', "worldbody"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_names_file_and_element(tmp_path, case):
    text, error, fragments = BAD[case]
    path = tmp_path / "bad.xml"
    path.write_text(text)
    with pytest.raises(error) as info:
        read_mjcf(path)
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_unknown_joint_type_lists_registered_mjcf_types(tmp_path, screw_plugin):
    path = tmp_path / "bad.xml"
    path.write_text(_BODY.format('<joint name="j" type="hinj"/>'))
    with pytest.raises(UnknownNameError) as info:
        read_mjcf(path)
    message = str(info.value)
    for fragment in [
        "bad.xml:4",
        '<joint name="j">',
        "'hinj'",
        "hinge",
        "slide",
        "ball",
        "free",
        "screw",
    ]:
        assert fragment in message, (fragment, message)


def test_error_in_included_file_names_that_file(tmp_path):
    (tmp_path / "part.xml").write_text(
        '<mujoco>\n<body name="c">\n<joint axis="1 2"/>\n</body>\n</mujoco>'
    )
    (tmp_path / "main.xml").write_text(_BODY.format('<include file="part.xml"/>'))
    with pytest.raises(ModelFileError, match=r"part\.xml:3: <joint>"):
        read_mjcf(tmp_path / "main.xml")
    (tmp_path / "part.xml").write_text('<mujoco>\n<include file="gone.xml"/>\n</mujoco>')
    with pytest.raises(ModelFileError, match=r'part\.xml:2: <include file="gone.xml">'):
        read_mjcf(tmp_path / "main.xml")
