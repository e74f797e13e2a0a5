"""A robot's whole JointState: readings of joints that are not coordinates of the model.

A Franka Panda's ``/joint_states`` carries both fingers, the second a ``<mimic>`` of the first;
every real robot's carries joints the calibrated model does not drive. They are left out with one
line naming them and why, a mimic follower checks its leader's reading, a constant reading is
said to be one, and an offset the data do not determine has an infinite std (null in
report.json), never ``± 0``.
"""

from __future__ import annotations

import copy
import importlib
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.identify.chain import TrackedChain, read_coordinates
from kinid.identify.config import IdentifyConfig
from kinid.recording.io import write_recording
from kinid.runs.outputs import write_run
from kinid.tools.calibration_sim import simulate_calibration
from kinid.tools.summary import summary_lines

identify = importlib.import_module("kinid.identify.run").identify

REPO = Path(__file__).resolve().parents[1]
ARM = REPO / "models" / "arm_6dof.urdf"
FAST = {"refine_iterations": 30}
FRAMES = 60
GRIPPER = """
  <link name="finger_left"/>
  <link name="finger_right"/>
  <link name="finger_third"/>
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
  <joint name="finger_joint3" type="prismatic">
    <parent link="flange"/><child link="finger_third"/>
    <origin xyz="0.01 0 0.05"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/>
    <mimic joint="finger_joint1" multiplier="-0.5" offset="0.01"/>
  </joint>
</robot>"""
"""A gripper on the arm's flange: finger 1 is a coordinate, fingers 2 and 3 mimic it."""
DISAGREEMENT_MM = 0.5
"""How far finger 3's reading is from ``-0.5 · finger 1 + 0.01`` in every frame (±, alternating)."""
EXTRA = {"gripper_status": "not in the model", "flange_joint": "a fixed joint"}


@pytest.fixture(scope="module")
def panda_like(tmp_path_factory) -> tuple[Path, kinid.Recording]:
    """The arm with the gripper as a file, and a recording whose readings hold every joint.

    The gripper never moves (finger 1's reading is constant); finger 2's reading is its
    leader's, finger 3's disagrees with its mimic rule by :data:`DISAGREEMENT_MM`.
    """
    path = tmp_path_factory.mktemp("panda") / "arm_gripper.urdf"
    path.write_text(ARM.read_text().replace("</robot>", GRIPPER))
    truth = kinid.load_robot(path)
    truth.joint("finger_joint1").range = (0.02, 0.02)
    recording, _ = simulate_calibration(truth, "flange", FRAMES, noise_mm=0.2, seed=4)
    joints = dict(recording.joints)
    finger = joints["finger_joint1"]
    signs = np.where(np.arange(FRAMES) % 2 == 0, 1.0, -1.0)
    joints["finger_joint2"] = finger.copy()
    joints["finger_joint3"] = -0.5 * finger + 0.01 + 1e-3 * DISAGREEMENT_MM * signs
    joints["finger_joint3"][:10] = np.nan  # not read there: the check counts the others
    for name in EXTRA:
        joints[name] = np.linspace(0.0, 1.0, FRAMES)
    whole = kinid.Recording.from_arrays(recording.poses, recording.time, joints=joints)
    return path, whole


def test_a_whole_joint_state_is_calibrated_and_what_was_left_out_is_named(panda_like, tmp_path):
    path, recording = panda_like
    run = identify(kinid.load_robot(path), recording, IdentifyConfig(**FAST))
    data = run.report["data"]
    assert data["readings_left_out"] == {
        "finger_joint2": "a mimic follower of finger_joint1",
        "finger_joint3": "a mimic follower of finger_joint1",
        **EXTRA,
    }
    readings = run.report["joint_readings"]
    assert sorted(readings["coordinates"]) == sorted(kinid.load_robot(path).joint_names)
    checks = readings["mimic_checks"]
    assert checks["finger_joint2"]["rms_mm"] == pytest.approx(0.0, abs=1e-9)
    assert checks["finger_joint2"]["frames"] == FRAMES
    third = checks["finger_joint3"]
    assert third["rms_mm"] == pytest.approx(DISAGREEMENT_MM, rel=1e-6)
    assert (third["leader"], third["multiplier"], third["offset"]) == ("finger_joint1", -0.5, 0.01)
    assert third["frames"] == FRAMES - 10
    # the gripper never moves, and nothing measured moves with it: its offset is not determined
    finger = readings["coordinates"]["finger_joint1"]
    assert finger["constant"] is True
    assert finger["offset_std_mm"] == float("inf"), finger
    assert "no measured body moves with joint finger_joint1" in finger["offset_not_determined"]
    for name in ("finger_joint1", "finger_joint2"):  # the reason, not "a redundant joint"
        verdict = run.report["joints"][name]["identifiability"]
        assert verdict == "not determined by the data: it does not move in the recording", verdict
    for name in (f"joint{k}" for k in range(1, 7)):
        entry = readings["coordinates"][name]
        assert "constant" not in entry and 0.0 < entry["offset_std_deg"] < 1.0, (name, entry)
    lines = summary_lines(run.report, 1.0, tmp_path, [])
    left = [line for line in lines if "left out" in line and "joint readings" in line]
    assert left == [
        "joint readings left out (not coordinates of the model): finger_joint2 (a mimic "
        "follower of finger_joint1), finger_joint3 (a mimic follower of finger_joint1), "
        "gripper_status (not in the model), flange_joint (a fixed joint)"
    ]
    (finger_line,) = [line for line in lines if line.startswith("  finger_joint1: offset")]
    assert "± inf mm" in finger_line and "reading constant over the recording" in finger_line
    assert any(
        "mimic check: finger_joint3 reading vs -0.5 * finger_joint1 reading + 0.01: RMS 0.5 mm "
        f"over {FRAMES - 10} frames" in line
        for line in lines
    ), lines
    write_run(run, tmp_path / "run")
    written = json.loads((tmp_path / "run" / "report.json").read_text())
    entry = written["joint_readings"]["coordinates"]["finger_joint1"]
    assert entry["offset_std_mm"] is None  # inf is null in report.json, as the joints' std
    assert written["data"]["readings_left_out"] == data["readings_left_out"]
    again = summary_lines({**written, "joints": {}}, 1.0, tmp_path, [])  # the readings' lines
    assert [line for line in again if line.startswith("  finger_joint1:")] == [finger_line]
    assert summary_lines(written, 1.0, tmp_path, [])  # joints with null std print too
    shown = CliRunner().invoke(cli, ["show", str(tmp_path / "run")])
    assert shown.exit_code == 0, shown.output
    (shown_line,) = [x for x in shown.output.splitlines() if x.startswith("  finger_joint1: off")]
    assert "± inf mm (not determined by the data)" in shown_line, shown_line


def test_a_read_joint_that_never_moves_has_an_undetermined_offset() -> None:
    """Joint 3 pinned: its reading is constant, its line not determined, and its offset a
    fixed turn the lines below and the tracker take up: std inf, not the pseudo-inverse's."""
    truth = kinid.load_robot(ARM)
    truth.joint("joint3").range = (0.4, 0.4)
    recording, _ = simulate_calibration(truth, "flange", FRAMES, noise_mm=0.2, seed=2)
    run = identify(kinid.load_robot(ARM), recording, IdentifyConfig(**FAST))
    entry = run.report["joint_readings"]["coordinates"]["joint3"]
    assert entry["constant"] is True
    assert entry["offset_std_deg"] == float("inf"), entry
    assert entry["offset_not_determined"] == "the data do not determine joint joint3's line"
    assert "data" in run.report and "readings_left_out" not in run.report["data"]
    for name in ("joint1", "joint2", "joint4", "joint5", "joint6"):
        assert 0.0 < run.report["joint_readings"]["coordinates"][name]["offset_std_deg"] < 1.0


def test_each_reading_left_out_says_why() -> None:
    mimic = kinid.load_robot(REPO / "tests" / "models" / "urdf" / "mimic.urdf")
    read, left_out = read_coordinates(mimic, ["finger_b_joint", "finger_a_joint", "wheel"])
    assert read == ["finger_a_joint"]
    assert left_out == {
        "finger_b_joint": "a mimic follower of finger_a_joint",
        "wheel": "not in the model",
    }
    floating = kinid.load_robot(REPO / "tests" / "models" / "urdf" / "floating.urdf")
    assert read_coordinates(floating, ["root", "knee"]) == (["knee"], {"root": "a free joint"})


def test_identify_on_the_command_line_prints_the_left_out_readings_once(panda_like, tmp_path):
    path, recording = panda_like
    data = tmp_path / "whole.npz"
    write_recording(recording, data)
    out = tmp_path / "run"
    args = ["identify", "--robot", str(path), "--data", str(data), "--out", str(out)]
    result = CliRunner().invoke(cli, [*args, "--refine-iterations", "30", "--no-explore"])
    assert result.exit_code == 0, result.output
    assert result.output.count("joint readings left out") == 1
    assert "finger_joint2 (a mimic follower of finger_joint1)" in result.output
    assert "gripper_status (not in the model), flange_joint (a fixed joint)" in result.output
    report = json.loads((out / "report.json").read_text())
    assert set(report["data"]["readings_left_out"]) == {"finger_joint2", "finger_joint3", *EXTRA}


def test_the_chain_keeps_no_reading_of_a_joint_without_coordinates() -> None:
    """A static base is not made a registered chain's body by readings that are all left out."""
    model = copy.deepcopy(kinid.load_robot(ARM))
    chain = TrackedChain(
        model, ["base_link", "flange"], readings=["flange_joint"], static_root=True
    )
    assert chain.readings is None and chain.static_root is None
    assert chain.anchor_name == "base_link"
    assert chain.readings_left_out == {"flange_joint": "a fixed joint"}
