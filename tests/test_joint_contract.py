"""The joint contract end to end, with a third-party two-DOF joint type (a universal joint).

Every stage reaches a joint only through :class:`kinid.JointType`'s methods: a plugin's lines are
perturbed, reported, evaluated and gauged like the built-ins', and a plugin whose parameters
happen to be called ``axis_raw``/``point`` is left alone.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.geometry import (
    normalize,
    np_axis_angle_quat,
    np_matrix_to_quat,
    np_quat_to_matrix,
    rodrigues,
)
from kinid.identify.chain import TrackedChain
from kinid.identify.gauges.canonical import canonicalize
from kinid.identify.learning.training import TrainSettings
from kinid.identify.run import DEFAULT_STAGES, IdentifyConfig, identify
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.model.joint_element import JointElement
from kinid.model.joint_type import AXES, POSITIONS, JointType
from kinid.model.spec import JointSpec
from kinid.plugins.manager import joint_types
from kinid.tools.evaluate import compare_joints, summary
from kinid.tools.simulate import perturb, simulate

from . import universal_joint

ARM_URDF = """<robot name="arm">
  <link name="upper"/>
  <link name="mid"/>
  <link name="hand"/>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="mid"/>
    <origin xyz="0 0 -0.3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="2.0" effort="1" velocity="1"/>
  </joint>
  <joint name="wrist" type="universal">
    <parent link="mid"/><child link="hand"/>
    <origin xyz="0.02 0 -0.25" rpy="0.1 0 0"/>
    <axis xyz="1 0 0.2"/>
    <axis2 xyz="0 1 0"/>
    <limit lower="-0.8" upper="0.9"/>
    <limit2 lower="-0.5" upper="0.6"/>
  </joint>
</robot>
"""

WRIST_MJCF = """<mujoco model="wrist">
  <compiler angle="degree"/>
  <default>
    <default class="cardan"><joint type="universal" axis2="0 1 0" range2="-30 40"/></default>
  </default>
  <worldbody>
    <body name="forearm">
      <body name="hand" pos="0 0 -0.25">
        <frame euler="0 0 90">
          <joint name="wrist" class="cardan" axis="1 0 0" pos="0.01 0 0" range="-45 50"/>
        </frame>
        <joint name="ball" type="ball" range="0 60"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def universal(register_plugin):
    """The universal joint type, registered for one test."""
    register_plugin(universal_joint, name="universal")
    return universal_joint.UniversalJoint


@pytest.fixture
def arm(universal, tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(ARM_URDF)
    return kinid.load_robot(path)


def _angle_deg(a, b) -> float:
    a, b = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    return math.degrees(math.acos(min(1.0, abs(float(a @ b)))))


# --- readers hand the plugin its whole element -------------------------------------------------


def test_urdf_limit_and_own_children_reach_read_spec(arm):
    wrist = arm.joint("wrist")
    assert wrist.dof_limits() == [(-0.8, 0.9), (-0.5, 0.6)]
    np.testing.assert_allclose(wrist.lines()[1].axis, [0.0, 1.0, 0.0])
    ranges = arm.joint_ranges().numpy()
    columns = arm.joint_columns("wrist")
    np.testing.assert_array_equal(ranges[list(columns)], [[-0.8, 0.9], [-0.5, 0.6]])
    np.testing.assert_array_equal(ranges[arm.joint_columns("elbow")[0]], [-0.2, 2.0])


def test_urdf_element_errors_name_the_file_and_line(universal, tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text(ARM_URDF.replace('<limit2 lower="-0.5" upper="0.6"/>', '<limit2 lower="1"/>'))
    where = r"bad\.urdf:\d+: <joint name='wrist'>: <limit2>"
    with pytest.raises(kinid.ModelFileError, match=where):
        kinid.load_robot(path)


def test_a_mimic_on_the_two_dof_joint_is_refused_at_load_naming_both_joints(universal, tmp_path):
    """A mimic follows one coordinate: a 2-DOF follower used to get one column and crash."""
    path = tmp_path / "mimic.urdf"
    path.write_text(
        ARM_URDF.replace('<axis2 xyz="0 1 0"/>', '<axis2 xyz="0 1 0"/><mimic joint="elbow"/>')
    )
    with pytest.raises(
        kinid.ModelStructureError, match=r"'wrist' \(universal, 2 DOF\) cannot follow 'elbow'"
    ):
        kinid.load_robot(path)
    result = CliRunner().invoke(
        cli, ["simulate", "--robot", str(path), "--out", str(tmp_path / "s.npz")]
    )
    assert (
        result.exit_code != 0
        and result.exception is None
        or isinstance(result.exception, SystemExit)
    )
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "'wrist'" in lines[0] and "'elbow'" in lines[0]
    assert not (tmp_path / "s.npz").exists()


def test_mjcf_hands_over_attributes_after_defaults_with_frame_and_angle_unit(universal, tmp_path):
    path = tmp_path / "wrist.xml"
    path.write_text(WRIST_MJCF)
    model = kinid.load_robot(path)
    wrist = model.joint("wrist")
    first, second = wrist.lines()
    np.testing.assert_allclose(first.axis, [0.0, 1.0, 0.0], atol=1e-12)  # the <frame> turns it
    np.testing.assert_allclose(second.axis, [-1.0, 0.0, 0.0], atol=1e-12)  # the plugin's own too
    np.testing.assert_allclose(first.point, [0.0, 0.01, 0.0], atol=1e-12)
    low, high = wrist.dof_limits()[1]  # range2 from the default class, in degrees
    assert math.isclose(low, math.radians(-30)) and math.isclose(high, math.radians(40))
    assert "axis2" not in wrist.attrs  # read by the plugin, not written back as an attribute
    bound = math.radians(60)
    np.testing.assert_allclose(model.joint("ball").dof_limits(), [(-bound, bound)] * 3)
    ranges = model.joint_ranges().numpy()
    np.testing.assert_allclose(ranges[list(model.joint_columns("ball"))], [[-bound, bound]] * 3)


def test_per_dof_limits_of_ball_free_and_a_minimal_plugin():
    registry = joint_types()
    free = registry.get("free")(JointSpec("f", "free"))
    assert free.dof_limits() == [None] * 6 and len(free.dof_kinds()) == 6
    ball = registry.get("ball")(JointSpec("b", "ball"))
    assert ball.dof_limits() == [None] * 3
    decoy = _Decoy(JointSpec("d", "decoy", range=(-1.0, 1.0)))
    assert decoy.dof_limits() == [(-1.0, 1.0)] and decoy.lines() == []
    with pytest.raises(kinid.ConfigError, match="has 0 line"):
        decoy.set_line(0, np.array([1.0, 0, 0]), np.zeros(3))


def test_a_read_spec_written_for_the_attribute_dict_still_reads_the_element(tmp_path):
    from lxml import etree

    text = '<joint name="j" type="screw" pitch="0.01"><limit lower="1"/></joint>'
    element = etree.fromstring(text)
    source = JointElement("urdf", element, dict(element.attrib), str(tmp_path / "m.urdf"))
    assert source["pitch"] == "0.01" and "pitch" in source and source.get("nope") is None
    assert dict(source) == {"name": "j", "type": "screw", "pitch": "0.01"}
    assert source.child("limit").get("lower") == "1" and source.children("mimic") == []
    error = source.error("bad limit", source.child("limit"))
    assert "m.urdf:1: <joint name='j'>: <limit>: bad limit" in str(error)


# --- simulate, report, evaluate ----------------------------------------------------------------


def test_perturb_tilts_both_axes_and_moves_the_shared_centre_once(arm):
    start = perturb(arm, 10.0, 5.0, seed=2)
    before, after = arm.joint("wrist").lines(), start.joint("wrist").lines()
    for old, new in zip(before, after, strict=True):
        assert _angle_deg(old.axis, new.axis) == pytest.approx(10.0, abs=1e-9)
        assert np.linalg.norm(new.point - old.point) == pytest.approx(0.005, abs=1e-12)
    np.testing.assert_array_equal(after[0].point, after[1].point)


def test_simulate_cli_writes_a_start_with_both_axes_tilted(arm, tmp_path):
    robot = tmp_path / "arm.urdf"
    out = tmp_path / "sim"
    result = CliRunner().invoke(
        cli,
        ["simulate", "--robot", str(robot), "--out", str(out), "--frames", "50"]
        + ["--perturb-deg", "7", "--perturb-mm", "0"],
    )
    assert result.exit_code == 0, result.output
    start = kinid.load_robot(out / "start.xml")  # the universal joint written as two hinges
    axes = [start.joint(n).lines()[0].axis for n in ("wrist", "wrist__2")]
    for true, tilted in zip(arm.joint("wrist").lines(), axes, strict=True):
        assert _angle_deg(true.axis, tilted) == pytest.approx(7.0, abs=1e-6)


def test_report_gives_both_axes_in_both_frames_and_evaluate_both_errors(arm, tmp_path):
    tracked = {"upper": "upper", "mid": "mid", "hand": "hand"}
    truth = joint_geometry(arm, tracked)
    entry = truth["wrist"]
    assert len(entry["axes_in_parent"]) == len(entry["axes_in_child"]) == 2
    poses = {n: p.detach().numpy() for n, p in arm(torch.zeros(arm.n_dof)).items()}
    frame = arm.joint_frame_poses()["wrist"].detach().numpy()
    for k, line in enumerate(arm.joint("wrist").lines()):
        world = frame[:3, :3] @ line.axis
        parent, child = poses["mid"][:3, :3].T @ world, poses["hand"][:3, :3].T @ world
        np.testing.assert_allclose(entry["axes_in_parent"][k], parent, atol=1e-15)
        np.testing.assert_allclose(entry["axes_in_child"][k], child, atol=1e-15)
        centre = frame[:3, :3] @ line.point + frame[:3, 3]  # the centre is reported as it is
        in_child = poses["hand"][:3, :3].T @ (centre - poses["hand"][:3, 3])
        np.testing.assert_allclose(entry["points_in_child"][k], in_child, atol=1e-15)
    assert entry["axis_in_parent"] == entry["axes_in_parent"][0]  # one-axis readers still work
    elbow = truth["elbow"]
    assert elbow["axes_in_parent"] == [elbow["axis_in_parent"]]

    found = joint_geometry(perturb(arm, 3.0, 0.0, seed=4), tracked)
    errors = compare_joints({"joints": found}, {"joints": truth})["wrist"]
    assert [e["line"] for e in errors["parent"]["lines"]] == [0]  # line 1 turns with q1
    assert [e["line"] for e in errors["child"]["lines"]] == [1]
    for side in ("parent", "child"):
        assert errors[side]["axis_deg"] == pytest.approx(3.0, abs=1e-6)
    (tmp_path / "truth.json").write_text(json.dumps({"joints": truth}))
    (tmp_path / "report.json").write_text(json.dumps({"joints": found}))
    result = CliRunner().invoke(
        cli, ["evaluate", "--report", str(tmp_path), "--truth", str(tmp_path / "truth.json")]
    )
    assert result.exit_code == 0, result.output
    rows = {tuple(line.split()[:2]): line.split() for line in result.output.splitlines()}
    assert float(rows[("wrist[0]", "parent")][3]) == pytest.approx(3.0, abs=1e-3)
    assert float(rows[("wrist[1]", "child")][3]) == pytest.approx(3.0, abs=1e-3)
    assert summary(compare_joints({"joints": found}, {"joints": truth}))["entries"] == 4


def test_a_universal_joint_identifies_and_exports(arm, tmp_path):
    recording, truth, _ = simulate(arm, 300, noise_mm=0.1, noise_deg=0.05, seed=1)
    config = IdentifyConfig(
        seed=0, refine=False, warmup_epochs=2, train=TrainSettings(epochs=2, batch_size=100)
    )
    run = identify(perturb(arm, 2.0, 2.0, seed=0), recording, config)
    entry = run.report["joints"]["wrist"]
    assert len(entry["axes_in_parent"]) == 2 and None not in entry["axes_in_child"]
    errors = compare_joints(run.report, truth)["wrist"]
    assert errors["parent"]["axis_deg"] is not None and errors["child"]["axis_deg"] is not None
    run.model.to_mjcf(tmp_path / "out.xml")
    run.model.to_urdf(tmp_path / "out.urdf")
    assert {"wrist", "wrist__2"} <= set(kinid.load_robot(tmp_path / "out.xml").joints())


def test_the_functional_start_puts_a_dominant_axis_of_the_universal_joint_on_the_data(
    universal, tmp_path
):
    path = tmp_path / "arm.urdf"  # the second hinge barely moves: the first carries the motion
    path.write_text(ARM_URDF.replace('lower="-0.5" upper="0.6"', 'lower="-0.005" upper="0.005"'))
    true = kinid.load_robot(path)
    recording, truth, _ = simulate(true, 400, noise_mm=0.05, noise_deg=0.02, seed=3)
    start = perturb(true, 8.0, 0.0, seed=5)
    config = IdentifyConfig(seed=0, init="functional", warmup_epochs=1)
    run = identify(start, recording, config, stages=DEFAULT_STAGES[:2])  # prepare, initial guess
    pair = run.initial_guess["pairs"]["hand"]
    assert pair["joint"] == "wrist" and pair["dof"] == 0 and pair["axis_planarity"] > 0.8
    true_axis = truth["joints"]["wrist"]["axes_in_parent"][0]  # in the measured frame of "mid"
    tilted = start.joint("wrist").lines()[0].axis
    assert _angle_deg(tilted, true.joint("wrist").lines()[0].axis) > 7.9
    tracked = dict(zip(run.chain.bodies, run.chain.trackers, strict=True))
    found = joint_geometry(run.model, tracked)["wrist"]["axes_in_parent"][0]
    assert _angle_deg(found, true_axis) < 1.0, found


# --- gauges ------------------------------------------------------------------------------------


def _tracked_arm(arm, seed=0):
    chain = TrackedChain(arm, ["upper", "mid", "hand"])
    rng = np.random.default_rng(seed)
    index = {n: i for i, n in enumerate(arm.frame_names)}
    with torch.no_grad():
        for tracker in chain.trackers[1:]:
            vector = rng.normal(size=3)
            rot = np_quat_to_matrix(np_axis_angle_quat(vector, 0.5 * np.linalg.norm(vector)))
            offset = arm.frame_transforms[index[tracker]]
            offset.quat_raw.copy_(torch.as_tensor(np_matrix_to_quat(rot)))
            offset.pos.copy_(torch.as_tensor(rng.normal(scale=0.02, size=3)))
    return chain


def _predict(chain, q):
    return chain(q, torch.eye(4, dtype=torch.float64)[:3].expand(len(q), 3, 4))


def test_gauge_restores_senses_slides_a_hinge_and_keeps_the_centre(arm):
    elbow, wrist = arm.joint("elbow"), arm.joint("wrist")
    line = elbow.lines()[0]
    elbow.set_line(0, line.axis, line.point + 0.04 * line.axis)  # the hinge's point slides
    centre = wrist.lines()[0].point + np.array([0.003, -0.002, 0.001])
    wrist.set_line(0, wrist.lines()[0].axis, centre)  # a centre off the frame's origin
    chain = _tracked_arm(arm)
    start = copy.deepcopy(arm)
    scale, offset = wrist.flip_sense(1)  # a run that ended with the second axis reversed
    column = arm.joint_columns("wrist")[1]
    q = torch.as_tensor(np.random.default_rng(1).uniform(-0.4, 0.4, size=(30, arm.n_dof)))
    q_run = q.clone()
    q_run[:, column] = scale * q[:, column] + offset
    before = _predict(chain, q_run)
    fix = canonicalize(arm, start, chain)
    assert fix.flipped == ["wrist[1]"]
    assert set(fix.slid_mm) == {"elbow"} and fix.slid_mm["elbow"] == pytest.approx(40.0)
    np.testing.assert_array_equal(wrist.lines()[0].point, centre)  # the centre is not slid
    np.testing.assert_allclose(wrist.lines()[1].axis, start.joint("wrist").lines()[1].axis)
    assert wrist.dof_limits()[1] == (-0.5, 0.6)  # the limits followed both flips
    after = _predict(chain, torch.as_tensor(fix.scale) * q_run + torch.as_tensor(fix.offset))
    torch.testing.assert_close(before, after, atol=1e-12, rtol=0)
    torch.testing.assert_close(after, _predict(chain, q), atol=1e-12, rtol=0)


def test_an_angle_offset_above_is_carried_through_the_universal_joint(arm):
    start = copy.deepcopy(arm)  # without trackers: their twist about the elbow is an offset
    chain = _tracked_arm(arm)
    wrist = arm.joint("wrist")
    first, second = (line.axis for line in wrist.lines())
    q = torch.as_tensor(np.random.default_rng(2).uniform(-0.4, 0.4, size=(30, arm.n_dof)))
    before = _predict(chain, q)
    fix = canonicalize(arm, start, chain)
    assert set(fix.angle_offset_deg) == {"elbow"}  # the wrist is no hinge: its offset stays
    after = _predict(chain, torch.as_tensor(fix.scale) * q + torch.as_tensor(fix.offset))
    torch.testing.assert_close(before, after, atol=1e-12, rtol=0)
    moved = [line.axis for line in wrist.lines()]
    assert _angle_deg(moved[0], first) > 1.0  # turned with the elbow's content, rigidly
    assert math.isclose(float(moved[0] @ moved[1]), float(first @ second), abs_tol=1e-12)


class _Decoy(JointType):
    """A joint whose parameters are called ``axis_raw`` and ``point`` with another meaning.

    It turns about the z axis through ``point`` and slides ``0.01·(q - ref)`` along
    ``axis_raw`` (a coupling direction, not its axis); it declares no lines.
    """

    type_name = "decoy"
    ndof = 1
    angular = True
    parameter_groups = {"axis_raw": AXES, "point": POSITIONS}

    def __init__(self, spec):
        super().__init__(spec)
        self.axis_raw = torch.nn.Parameter(torch.tensor(spec.axis / np.linalg.norm(spec.axis)))
        self.point = torch.nn.Parameter(torch.tensor(spec.pos))

    def transform(self, q):
        z = torch.tensor([0.0, 0.0, 1.0], dtype=q.dtype)
        theta = q[:, 0] - self.ref
        rot = rodrigues(z, theta)
        return rot, self.point - rot @ self.point + 0.01 * theta[:, None] * normalize(self.axis_raw)

    def to_spec(self):
        axis, point = self.axis_raw.detach().numpy(), self.point.detach().numpy()
        return JointSpec(self.name, self.type_name, axis, point)

    def to_mjcf(self):
        raise kinid.ExportError("decoy")

    def to_urdf(self):
        raise kinid.ExportError("decoy")


class _DecoyPlugin:
    @kinid.hookimpl
    def register_joint_types(self, register):
        register(_Decoy)


def test_a_joint_reusing_the_names_axis_and_point_is_neither_flipped_nor_slid(register_plugin):
    register_plugin(_DecoyPlugin(), name="decoy")
    spec = kinid.ModelSpec(
        "decoy",
        [
            kinid.FrameSpec("base", None),
            kinid.FrameSpec(
                "arm",
                "base",
                pos=[0.0, 0.0, -0.3],
                joints=[JointSpec("d", "decoy", axis=[1.0, 0.2, 0.0], pos=[0.05, 0.02, 0.1])],
            ),
        ],
    )
    model = kinid.KinematicModel(spec)
    chain = TrackedChain(model, ["base", "arm"])
    start = copy.deepcopy(model)
    with torch.no_grad():
        start.joint("d").axis_raw.neg_()  # a start whose "axis" points the other way
    state = {k: v.clone() for k, v in model.state_dict().items()}
    q = torch.linspace(-1.0, 1.0, 20, dtype=torch.float64)[:, None]
    before = _predict(chain, q)
    fix = canonicalize(model, start, chain)
    assert not fix.changes_angles and fix.flipped == [] and fix.slid_mm == {}
    for key, value in model.state_dict().items():
        assert torch.equal(value, state[key]), key
    torch.testing.assert_close(_predict(chain, q), before, atol=1e-12, rtol=0)
    moved = perturb(model, 10.0, 5.0)
    assert torch.equal(moved.joint("d").axis_raw, model.joint("d").axis_raw)  # no lines: kept
    geometry = joint_geometry(model, {"base": "base", "arm": "arm"})["d"]
    assert geometry["axis_in_parent"] is None and geometry["axes_in_parent"] == [None]


def test_every_line_of_a_universal_joint_gets_its_standard_error(arm):
    recording, truth, _ = simulate(arm, 400, noise_mm=0.2, noise_deg=0.1, seed=2)
    config = IdentifyConfig(  # the refinement on: it gives the standard errors
        seed=0, warmup_epochs=2, train=TrainSettings(epochs=2, batch_size=100)
    )
    run = identify(perturb(arm, 1.0, 1.0, seed=0), recording, config)
    wrist = run.report["joints"]["wrist"]
    std = wrist["std"]
    for side in ("parent", "child"):
        axes, points = std[f"axes_in_{side}_deg"], std[f"points_in_{side}_mm"]
        assert len(axes) == len(points) == 2
        assert axes[0] == std[f"axis_in_{side}_deg"] and points[0] == std[f"point_in_{side}_mm"]
        assert all(0 < value < math.inf for value in points)  # the centre is fixed by both
    # the first axis seen from the hand turns with the second angle's offset, the second axis
    # seen from the forearm with the first's: those are not determined, the other two are
    assert 0 < std["axes_in_parent_deg"][0] < math.inf and std["axes_in_child_deg"][0] == math.inf
    assert std["axes_in_parent_deg"][1] == math.inf and 0 < std["axes_in_child_deg"][1] < math.inf
    assert wrist["identifiability"] == "well determined"  # each line on its better side
    # the second line counts in the child frame (gauge-free there): an error of its std's size
    lines = compare_joints(run.report, truth)["wrist"]["child"]["lines"]
    [second] = [line for line in lines if line["line"] == 1]
    assert second["axis_deg"] < 5 * std["axes_in_child_deg"][1]
    assert second["line_mm"] < 5 * std["points_in_child_mm"][1]
    assert run.report["joints"]["elbow"]["std"]["axes_in_parent_deg"] == [
        run.report["joints"]["elbow"]["std"]["axis_in_parent_deg"]
    ]


def test_a_multi_step_plugin_joint_is_refused_by_to_pk_chain(universal, tmp_path):
    """pytorch-kinematics drives one joint per coordinate: a universal joint is an ExportError."""
    path = tmp_path / "arm.urdf"
    path.write_text(ARM_URDF)
    model = kinid.load_robot(path)
    with pytest.raises(kinid.ExportError, match=r"joint 'wrist' \(universal\) needs several"):
        model.to_pk_chain()
