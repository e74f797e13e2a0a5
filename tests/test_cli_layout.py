"""The CLI's layout (one module per command) and the logic moved out of it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from kinid.cli.main import cli
from kinid.recording.io import write_recording
from kinid.recording.recording import Recording
from kinid.recording.statistics import recording_statistics
from kinid.tools.grid import model_labels
from kinid.tools.summary import summary_lines

CLI_DIR = Path(__file__).resolve().parent.parent / "kinid" / "cli"


def test_every_command_lives_in_its_own_module_and_main_stays_small():
    for name, command in cli.commands.items():
        assert command.callback.__module__ != "kinid.cli.main", name
        assert command.callback.__module__.startswith("kinid.cli."), name
    for path in sorted(CLI_DIR.glob("*.py")):
        lines = len(path.read_text().splitlines())
        assert lines <= 300, f"{path.name} has {lines} lines"


def test_model_labels_number_repeated_stems():
    assert model_labels(["a/hand.urdf", "knee.xml"]) == ["hand", "knee"]
    assert model_labels(["a/hand.urdf", "b/hand.xml"]) == ["0-hand", "1-hand"]


def _report(converged: bool) -> dict:
    return {
        "metrics": {"val_mse": 0.00123, "train_mse": 0.001, "val_pos_rmse_mm": 1.5},
        "training": {"stop_reason": "epochs"},
        "joints": {
            "j1": {
                "type": "revolute",
                "parent_frame": "base",
                "child_frame": None,
                "axis_in_parent": [0.0, 0.0, 1.0],
                "point_in_parent": [0.01, -0.002, 0.0],
                "std": {"axis_in_parent_deg": 0.25, "point_in_parent_mm": 0.5},
                "identifiability": "poorly identifiable (point)",
            },
            "s1": {
                "type": "prismatic_point",
                "parent_frame": "base",
                "child_frame": "link",
                "axis_in_parent": None,
                "point_in_parent": [0.0, 0.0, 0.0],
                "axis_in_child": None,
                "point_in_child": [0.001, 0.0, 0.0],
                "std": {"point_in_child_mm": 0.125},
            },
        },
        "refinement": {"iterations": 7, "converged": converged, "frames": 90},
        "timing": {"prepare": 0.04, "refine": 3.25, "total": 12.34},
    }


def test_summary_lines_give_fit_joints_refinement_and_files():
    lines = summary_lines(_report(False), 12.34, Path("run"), ["z.json", "a.urdf"])
    assert lines == [
        "val_mse 0.00123 (train 0.001)  val position RMSE 1.500 mm  rotation RMSE nan°"
        "  [epochs, 12.3 s]",
        "  j1 (revolute)  |  in base: axis +0.0000 +0.0000 +1.0000 point (+10.00 -2.00 +0.00) mm"
        " ± 0.250° / 0.500 mm",
        "    warning: j1 is poorly identifiable (point)",
        "  s1 (prismatic_point)  |  in base: point (+0.00 +0.00 +0.00) mm  |  "
        "in link: point (+1.00 +0.00 +0.00) mm ± 0.125 mm",
        "refinement: 7 iterations, NOT converged (raise --refine-iterations), on 90 frames; "
        "0 outlier frames left out",
        "time: 12.3 s: prepare 0.0 s, refine 3.2 s",
        "wrote run/: a.urdf, z.json",
    ]
    assert "converged, on 90" in summary_lines(_report(True), 1.0, Path("run"), [])[-3]
    rescued = _report(True)
    rescued["refinement"]["rescued_frames"] = 12
    line = summary_lines(rescued, 1.0, Path("run"), [])[-3]
    assert line.endswith("0 outlier frames left out; 12 frames with lost angles taken back")


def _recording() -> Recording:
    m = 10
    moving = np.tile(np.eye(4), (m, 1, 1))
    moving[:, 0, 3] = np.linspace(0.0, 0.2, m)
    gappy = np.tile(np.eye(4), (m, 1, 1))
    gappy[:, 1, 3] = np.linspace(0.0, 0.05, m)
    gappy[:4] = np.nan
    return Recording.from_arrays(
        {"a": moving, "b": gappy}, time=np.arange(m) / 50.0, meta={"format": "npz"}
    )


def test_recording_statistics_and_kinid_data_json_agree(tmp_path):
    recording = _recording()
    stats = recording_statistics(recording)
    assert stats["frames"] == 10
    assert stats["rate_hz"] == pytest.approx(50.0)
    assert stats["missing_fraction"] == pytest.approx(0.2)
    assert stats["bodies"] == {
        "a": {"missing_fraction": 0.0, "position_range_m": pytest.approx(0.2), "measured": "pose"},
        "b": {
            "missing_fraction": pytest.approx(0.4),
            "position_range_m": pytest.approx(0.05 * 5 / 9),
            "measured": "pose",
        },
    }
    path = tmp_path / "rec.npz"
    write_recording(recording, path)
    result = CliRunner().invoke(cli, ["data", str(path), "--json"])
    assert result.exit_code == 0, result.output
    shown = json.loads(result.output)
    assert shown["file"] == str(path)
    assert shown == {"file": str(path), **json.loads(json.dumps(stats, default=str))}
    text = CliRunner().invoke(cli, ["data", str(path)])
    assert "  b: 40.0 % missing, moves over 27.8 mm" in text.output


def test_the_summary_of_a_report_read_back_prints_an_infinite_std_as_inf():
    """report.json writes an infinite std as null; the summary must not fail on it."""
    report = json.loads(json.dumps(_report(True)))
    report["joints"]["j1"]["std"] = {"axis_in_parent_deg": None, "point_in_parent_mm": None}
    line = summary_lines(report, 1.0, Path("run"), [])[1]
    assert line.endswith("point (+10.00 -2.00 +0.00) mm ± inf° / inf mm"), line
