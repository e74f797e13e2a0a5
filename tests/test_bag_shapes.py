"""Bags shaped as robots record them, through ``kinid identify`` (issue 25).

Each bag is written here with rosbags: a 1 kHz ``JointState`` stream against a 200 Hz laser
tracker with a known clock offset and the robot's ``/tf`` interleaved; a ``JointState`` with
joints the model lacks, a mimic follower and a gripper that never moves; and a bag whose tracker
and joint streams never overlap in time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.tools.calibration_sim import simulate_calibration
from kinid.tools.simulate import perturb
from kinid.tools.stream_sim import JOINT_TOPIC, simulate_moving_calibration

from .conftest import REPO
from .test_rosbag import JOINTS, POINT, TF, Bag

ARM = REPO / "models" / "arm_6dof.urdf"
ARM_JOINTS = [f"joint{k}" for k in range(1, 7)]
MAP = ("--map", "/tracker/point=flange")
FAST = ("--refine-iterations", "20", "--no-explore")
OFFSET_S = 0.015
"""The tracker PC's clock lags the robot's by this much (the reading of a frame stamped t is
the joint stream at t + OFFSET_S)."""
GRIPPER = """
  <link name="finger_left"/>
  <link name="finger_right"/>
  <joint name="finger_joint1" type="prismatic">
    <parent link="flange"/><child link="finger_left"/>
    <origin xyz="0 0.01 0.05"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/>
  </joint>
  <joint name="finger_joint2" type="prismatic">
    <parent link="flange"/><child link="finger_right"/>
    <origin xyz="0 -0.01 0.05"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/>
    <mimic joint="finger_joint1"/>
  </joint>
</robot>"""
"""A two-finger gripper on the arm's flange, finger 2 a mimic of finger 1 (a Panda's hand)."""


def _invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def _tf(bag: Bag, t: float) -> None:
    """The robot's own tf tree at ``t``: links in their parents' frames (left out)."""
    bag.pose("/tf", TF, t, (0.0, 0.0, 0.1), angle=t, frame="base_link", child="link1")
    bag.pose("/tf", TF, t, (0.3, 0.0, 0.0), angle=-t, frame="link1", child="link2")


@pytest.fixture(scope="module")
def streamed(tmp_path_factory) -> Path:
    """A moving arm: joint states at 1 kHz, the tracker at 200 Hz on a clock 15 ms behind."""
    truth = perturb(kinid.load_robot(ARM), 0.5, 2.0, seed=3)
    recording, _ = simulate_moving_calibration(
        truth, "flange", 10.0, tracker_hz=200, joint_hz=1000, time_offset_s=OFFSET_S, seed=3
    )
    bag, start = Bag(), 100.0
    names = list(recording.joints)
    stream_times = recording.joint_streams[names[0]].times
    values = np.stack([recording.joint_streams[n].values for n in names], axis=1)
    for k, t in enumerate(stream_times):
        bag.pose(JOINT_TOPIC, JOINTS, start + t, values[k], child=names)
        if k % 10 == 0:  # robot_state_publisher at 100 Hz, between the trackers' samples
            _tf(bag, start + t + 1e-4)
    for k, t in enumerate(recording.time):
        if stream_times[0] <= t + OFFSET_S <= stream_times[-1]:  # while the robot streams
            bag.pose(
                "/tracker/point", POINT, start + t, recording.points["flange"][k], frame="laser"
            )
    return bag.write(tmp_path_factory.mktemp("streamed") / "cal", "mcap")


@pytest.mark.slow
def test_a_1khz_joint_stream_against_a_200hz_tracker_gives_its_time_offset(streamed, tmp_path):
    out = tmp_path / "run"
    args = ["--data", streamed, *MAP, "--out", out, *FAST, "--refine-frames", "400"]
    result = _invoke("identify", "--robot", ARM, *args)
    assert result.exit_code == 0, result.output
    report = json.loads((out / "report.json").read_text())
    assert 1990 < report["data"]["frames"] <= 2000
    assert report["data"]["alignment"]["joint:joint1"]["rate_hz"] == pytest.approx(1000.0)
    assert report["data"]["tf_frames_left_out"] == {"link1": "base_link", "link2": "link1"}
    entry = report["time_offsets"][JOINT_TOPIC]
    assert 0 < entry["std_ms"] < 1.0, entry
    assert abs(entry["offset_ms"] - 1e3 * OFFSET_S) < 4 * entry["std_ms"], entry
    assert report["metrics"]["val_ik_pos_rmse_mm"] < 0.2  # 0.05 mm per axis: 0.087 in 3D


def _whole_joint_state_bag(folder: Path) -> tuple[Path, Path]:
    """The arm with a gripper as a file, and a dwell-to-dwell bag whose JointState has more."""
    robot = folder / "arm_gripper.urdf"
    robot.write_text(ARM.read_text().replace("</robot>", GRIPPER))
    truth = kinid.load_robot(robot)
    truth.joint("finger_joint1").range = (0.02, 0.02)  # the gripper never moves
    recording, _ = simulate_calibration(truth, "flange", 40, measure="point", seed=5)
    joints = dict(recording.joints)
    joints["finger_joint2"] = joints["finger_joint1"].copy()  # its mimic rule: x1 + 0
    # not in the model; jumping like the arm's (a smooth one makes --time-offset auto estimate
    # an offset from the dwells: moving_streams judges the left-out readings too)
    joints["conveyor_joint"] = np.random.default_rng(1).uniform(0.0, 2.0, recording.n_frames)
    names = list(joints)
    bag = Bag()
    for k, t in enumerate(recording.time):
        bag.pose("/tracker/point", POINT, 50.0 + t, recording.points["flange"][k], frame="laser")
        bag.pose("/joint_states", JOINTS, 50.0 + t, [joints[n][k] for n in names], child=names)
        _tf(bag, 50.0 + t + 0.01)
    return robot, bag.write(folder / "cal", "sqlite3")


def test_a_joint_state_with_extra_joints_a_mimic_and_a_constant_gripper(tmp_path):
    robot, data = _whole_joint_state_bag(tmp_path)
    out = tmp_path / "run"
    result = _invoke("identify", "--robot", robot, "--data", data, *MAP, "--out", out, *FAST)
    assert result.exit_code == 0, result.output
    left = [line for line in result.output.splitlines() if "left out" in line and "joint" in line]
    assert left == [
        "joint readings left out (not coordinates of the model): finger_joint2 (a mimic "
        "follower of finger_joint1), conveyor_joint (not in the model)"
    ], result.output
    report = json.loads((out / "report.json").read_text())
    assert report["data"]["readings_left_out"] == {
        "finger_joint2": "a mimic follower of finger_joint1",
        "conveyor_joint": "not in the model",
    }
    readings = report["joint_readings"]
    assert readings["mimic_checks"]["finger_joint2"]["rms_mm"] == pytest.approx(0.0, abs=1e-9)
    finger = readings["coordinates"]["finger_joint1"]
    assert finger["constant"] is True and finger["offset_std_mm"] is None  # inf: not determined
    assert report["time_offsets"] is None  # dwells: the offset neither matters nor shows
    assert report["metrics"]["val_ik_pos_rmse_mm"] < 1.0


def test_a_tracker_and_joint_states_that_never_overlap_are_one_line_and_nothing_written(
    tmp_path,
):
    bag = Bag()
    for k in range(20):
        bag.pose("/tracker/point", POINT, 10.0 + k / 10, (0.1 * k, 0.0, 0.5), frame="laser")
        bag.pose("/joint_states", JOINTS, 30.0 + k / 10, (0.01 * k,) * 6, child=ARM_JOINTS)
        _tf(bag, 30.0 + k / 10)
    data = bag.write(tmp_path / "cal", "mcap")
    out = tmp_path / "run"
    result = _invoke("identify", "--robot", ARM, "--data", data, *MAP, "--out", out, *FAST)
    assert result.exit_code != 0 and isinstance(result.exception, SystemExit), result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    assert "topic /joint_states" in lines[0] and "do not overlap" in lines[0], lines[0]
    assert not out.exists()
