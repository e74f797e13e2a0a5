"""Adversarial inputs end in one clear line, never a traceback, a hang or a stray file."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import ConfigError

REPO = Path(__file__).parents[1]


def one_error_line(result) -> str:
    assert result.exit_code != 0, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert lines and lines[-1].startswith("Error:"), result.output
    return lines[-1]


def test_ctrl_c_while_importing_exits_quietly(tmp_path: Path) -> None:
    script = tmp_path / "interrupt.py"
    script.write_text(
        "import os, signal, sys, threading\n"
        "sys.argv[0] = 'kinid'\n"
        "threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT)).start()\n"
        "import kinid\n"
        "print('imported')\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=REPO
    )
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and "kinid: interrupted" in done.stderr


def test_a_program_importing_kinid_keeps_its_keyboard_interrupt(tmp_path: Path) -> None:
    script = tmp_path / "interrupt.py"
    script.write_text(
        "import os, signal, threading\n"
        "threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT)).start()\n"
        "try:\n"
        "    import kinid\n"
        "except KeyboardInterrupt:\n"
        "    print('caught')\n"
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=REPO)
    # not turned into the command line's quiet exit (an interrupt inside an extension module's
    # initialisation may surface as another error, so only that is asserted)
    assert done.returncode != 130 and "kinid: interrupted" not in done.stderr, done.stderr


def _static_recording(tmp_path: Path) -> Path:
    pose = np.tile(np.eye(4), (20, 1, 1))
    moved = pose.copy()
    moved[:, 2, 3] = 0.1
    path = tmp_path / "zero.npz"
    np.savez(path, a=pose, b=moved)
    return path


def test_a_model_without_joint_coordinates_is_refused_before_training(tmp_path: Path) -> None:
    model = tmp_path / "zero.urdf"
    model.write_text(
        '<robot name="z"><link name="a"/><link name="b"/><joint name="f" type="fixed">'
        '<parent link="a"/><child link="b"/><origin xyz="0 0 0.1"/></joint></robot>'
    )
    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli,
        [
            "identify",
            "--robot",
            str(model),
            "--data",
            str(_static_recording(tmp_path)),
            "--out",
            str(out),
            "--epochs",
            "1",
        ],
    )
    assert "no joint coordinates" in one_error_line(result)
    assert not out.exists()


def test_huge_encoder_is_refused_before_allocating() -> None:
    from kinid.plugins.manager import encoders

    model = kinid.load_robot(REPO / "models" / "hand.urdf")
    recording = kinid.read_recording(REPO / "models" / "hand_demo.npz")
    config = kinid.IdentifyConfig(
        train=kinid.TrainSettings(epochs=1),
        refine=False,
        explore=False,
        encoder_options={"hidden": "100000000,100000000"},
    )
    assert encoders().get("mlp")
    with pytest.raises(ConfigError, match=r"hidden=100000000,100000000 makes .* parameters"):
        kinid.identify(model, recording, config)


@pytest.mark.parametrize("delimiter", [";", "\t"])
def test_spreadsheet_csv_delimiters(tmp_path: Path, delimiter: str) -> None:
    header = ["time"] + [f"hand.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
    rows = [
        ["0", "1,5", "2", "3", "1", "0", "0", "0"],
        ["0,1", "1,25", "2", "3", "1", "0", "0", "0"],
    ]
    if delimiter == "\t":
        rows = [[c.replace(",", ".") for c in row] for row in rows]
    path = tmp_path / "sheet.csv"
    path.write_text("\n".join(delimiter.join(r) for r in [header, *rows]) + "\n")
    recording = kinid.read_recording(path)
    assert recording.bodies == ["hand"]
    np.testing.assert_allclose(recording.poses["hand"][:, 0, 3], [1.5, 1.25])
    np.testing.assert_allclose(recording.time, [0.0, 0.1])


def test_a_bad_csv_header_is_a_short_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    names = ";".join(f"marker number {k}.x" for k in range(60))
    path.write_text("time|" + names + "\n0|1\n")
    result = CliRunner().invoke(cli, ["data", str(path)])
    assert len(one_error_line(result)) < 400
