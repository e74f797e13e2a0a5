"""xacro models on the command line: --xacro-arg and --package in every command that reads a
model, and a calibration from a xacro model end to end (report, show --diff, --resume)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.recording.io import write_recording
from kinid.tools.calibration_sim import simulate_calibration
from kinid.tools.simulate import perturb

HERE = Path(__file__).resolve().parent / "models" / "xacro"
ARM = HERE / "ws" / "src" / "kinid_arm_description" / "urdf" / "arm.urdf.xacro"
GRIPPER = HERE / "ws" / "src" / "kinid_gripper"
ENV = ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH", "KINID_XACRO_ARGS", "KINID_PACKAGES")


@pytest.fixture(autouse=True)
def _no_ros(monkeypatch):
    for name in ENV:
        monkeypatch.delenv(name, raising=False)


def _run(*args) -> object:
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_show_and_convert_take_xacro_args_and_packages(tmp_path: Path) -> None:
    result = _run(
        "show", ARM, "--xacro-arg", "prefix:=left_", "--package", f"kinid_gripper={GRIPPER}"
    )
    assert result.exit_code == 0, result.output
    assert "left_finger_joint: prismatic" in result.output
    out = tmp_path / "arm.urdf"
    result = _run("convert", ARM, out, "--xacro-arg", "with_gripper:=false")
    assert result.exit_code == 0, result.output
    assert kinid.load_robot(out).joint_names == [
        "shoulder_joint",
        "upper_arm_joint",
        "forearm_joint",
    ]
    assert _run("convert", ARM, tmp_path / "arm.xml").exit_code == 0
    # options do not leak past the command
    assert "KINID_XACRO_ARGS" not in __import__("os").environ


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--xacro-arg", "prefix=left_"), "expected NAME:=VALUE (as xacro takes it)"),
        (("--xacro-arg", "colour:=red"), "--xacro-arg colour: not an argument the file declares"),
        (("--package", "kinid_gripper"), "expected NAME=DIR"),
        (("--package", "kinid_gripper=/nonexistent"), "--package kinid_gripper=/nonexistent: no"),
    ],
)
def test_bad_options_are_one_line_and_nothing_is_written(tmp_path, args, message) -> None:
    out = tmp_path / "arm.urdf"
    result = _run("convert", ARM, out, *args)
    assert result.exit_code != 0 and message in result.output, result.output
    assert not out.exists()


def test_a_bad_xacro_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    result = _run("simulate", "--robot", HERE / "bad" / "loop_a.xacro", "--out", out)
    assert result.exit_code != 0 and "include loop" in result.output
    assert len(result.output.strip().splitlines()) == 1, result.output
    assert not out.exists() or not any(out.iterdir())


def test_simulate_from_a_xacro(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    result = _run(
        "simulate",
        "--robot",
        ARM,
        "--xacro-arg",
        "prefix:=a_",
        "--out",
        out,
        "--frames",
        "50",
        "--track",
        "a_forearm",
    )
    assert result.exit_code == 0, result.output
    assert kinid.load_robot(out / "start.urdf").joint_names[0] == "a_shoulder_joint"


@pytest.mark.slow
def test_a_calibration_from_a_xacro_model(tmp_path: Path) -> None:
    """The arm (prefix left_, no gripper) measured at its forearm: report.json records the
    xacro, its arguments and packages; identified.urdf is the expansion with the changes;
    show RUN diffs against the expanded start; --resume refuses a changed included file."""
    args = {"prefix": "left_", "with_gripper": "false"}
    ws = tmp_path / "ws"
    shutil.copytree(HERE / "ws", ws)
    arm = ws / "src" / "kinid_arm_description" / "urdf" / "arm.urdf.xacro"
    nominal = kinid.load_robot(arm, xacro_args=args)
    truth = perturb(nominal, 0.5, 2.0, seed=3)
    recording, _ = simulate_calibration(truth, "left_forearm", 60, noise_mm=0.1, seed=1)
    data = tmp_path / "cal.npz"
    write_recording(recording, data)
    out = tmp_path / "run"
    common = ["--xacro-arg", "prefix:=left_", "--xacro-arg", "with_gripper:=false"]
    result = _run(
        "identify",
        "--robot",
        arm,
        *common,
        "--data",
        data,
        "--out",
        out,
        "--refine-iterations",
        "30",
        "--no-explore",
        "--quiet",
    )
    assert result.exit_code == 0, result.output
    report = json.loads((out / "report.json").read_text())
    record = report["model"]["xacro"]
    assert report["model"]["source"] == str(arm)
    assert record["args"] == args and record["arg_values"]["upper_length"] == "0.3"
    assert set(record["packages"]) == {"kinid_arm_description", "kinid_gripper"}
    assert len(record["files"]) == 3 and len(record["digest"]) == 64
    identified = out / "identified.urdf"
    assert "package://kinid_arm_description/meshes/link.stl" in identified.read_text()
    assert kinid.load_robot(identified).joint_names == nominal.joint_names
    result = _run("show", out)
    assert result.exit_code == 0, result.output
    assert f"differences from {arm}:" in result.output and "left_upper_arm" in result.output
    # resuming reads the inputs again as run.json has them; the digest covers the includes
    from kinid.runs.inputs import model_digest, read_inputs

    inputs = {"robot": str(arm), "data": str(data), "xacro_args": args, "packages": {}}
    inputs["digests"] = {"robot": model_digest(nominal, arm)}
    model, _ = read_inputs(inputs)
    assert model.joint_names == nominal.joint_names
    link = arm.parent / "link.xacro"
    link.write_text(link.read_text().replace('velocity="2"', 'velocity="3"'))
    with pytest.raises(kinid.KinidError, match="xacro or a file it includes differs"):
        read_inputs(inputs)
