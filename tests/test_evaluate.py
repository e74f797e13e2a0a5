"""Identified joints against a truth: gauge-free entries, sign-free angles, line distances."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.tools.evaluate import compare_joints, summary

from .conftest import REPO


def _entry(axis, point, frames=("femur", "tibia"), between=(0, 0)):
    return {
        "type": "revolute",
        "parent_frame": frames[0],
        "axis_in_parent": axis,
        "point_in_parent": point,
        "child_frame": frames[1],
        "axis_in_child": axis,
        "point_in_child": point,
        "joints_to_parent": between[0],
        "joints_to_child": between[1],
    }


def test_angle_is_sign_free_and_the_line_distance_ignores_sliding_along_the_axis():
    truth = {"joints": {"j": _entry([0, 1, 0], [0.01, 0.0, 0.0])}}
    tilt = math.radians(2.0)
    axis = np.array([0, -math.cos(tilt), math.sin(tilt)])
    point = np.array([0.01, 0.0, 0.002]) + 0.5 * axis  # 0.5 m along the identified axis
    found = {"joints": {"j": _entry(axis.tolist(), point.tolist())}}
    errors = compare_joints(found, truth)["j"]
    assert errors["parent"]["axis_deg"] == pytest.approx(2.0)
    # the true point is 2 mm from the identified line (the 0.5 m along the axis does not count)
    assert errors["parent"]["line_mm"] == pytest.approx(2.0, rel=1e-3)


def test_only_gauge_free_entries_in_the_same_frame_count():
    truth = {
        "joints": {
            "a": _entry([0, 1, 0], [0, 0, 0], between=(0, 2)),
            "b": _entry([1, 0, 0], [0, 0, 0], between=(1, 1)),
            "c": _entry([0, 0, 1], [0, 0, 0], frames=("femur", "shin")),
        }
    }
    found = {"joints": {name: _entry([0, 1, 0], [0, 0, 0]) for name in ("a", "b", "c")}}
    errors = compare_joints(found, truth)
    assert errors["a"]["parent"] is not None and errors["a"]["child"] is None
    assert errors["b"] == {"parent": None, "child": None}
    assert errors["c"]["child"] is None
    total = summary(errors)
    assert total["entries"] == 2 and total["max_axis_deg"] == pytest.approx(90.0)


def test_evaluate_command_on_a_model_against_itself(tmp_path):
    model = kinid.load_robot(REPO / "models" / "knee_3dof.xml")
    joints = joint_geometry(model, {"femur": "femur", "tibia": "tibia"})
    (tmp_path / "truth.json").write_text(json.dumps({"joints": joints}))
    (tmp_path / "report.json").write_text(json.dumps({"joints": joints}))
    result = CliRunner().invoke(
        cli, ["evaluate", "--report", str(tmp_path), "--truth", str(tmp_path / "truth.json")]
    )
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert any(line.split()[:2] == ["knee_flexion", "parent"] for line in lines)
    assert any(line.split()[:2] == ["knee_rotation", "child"] for line in lines)
    assert "knee_varus" not in result.output
    assert "2 entries: axis error max 0.0000°" in result.output
    data = json.loads(
        CliRunner()
        .invoke(
            cli,
            [
                "evaluate",
                "--report",
                str(tmp_path / "report.json"),
                "--truth",
                str(tmp_path / "truth.json"),
                "--json",
            ],
        )
        .output
    )
    assert data["summary"]["entries"] == 2 and np.isclose(data["summary"]["max_line_mm"], 0.0)
    bad = CliRunner().invoke(
        cli,
        [
            "evaluate",
            "--report",
            str(tmp_path / "nope.json"),
            "--truth",
            str(tmp_path / "truth.json"),
        ],
    )
    assert bad.exit_code == 1 and "cannot read JSON" in bad.output


def test_every_line_of_a_two_axis_joint_counts_once_and_old_reports_still_read():
    def two_lines(first, second):
        entry = _entry(first, [0.0, 0.0, 0.0])
        for side in ("parent", "child"):
            entry[f"axes_in_{side}"] = [first, second]
            entry[f"points_in_{side}"] = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        return entry

    tilt = math.radians(4.0)
    truth = {"joints": {"u": two_lines([1, 0, 0], [0, 1, 0])}}
    found = {"joints": {"u": two_lines([1, 0, 0], [0, math.cos(tilt), math.sin(tilt)])}}
    errors = compare_joints(found, truth)["u"]
    assert [line["line"] for line in errors["parent"]["lines"]] == [0]  # the axis next to it
    assert errors["parent"]["axis_deg"] == pytest.approx(0.0, abs=1e-9)
    assert [line["line"] for line in errors["child"]["lines"]] == [1]
    assert errors["child"]["axis_deg"] == pytest.approx(4.0)
    old = {"joints": {"j": _entry([0, 1, 0], [0.01, 0.0, 0.0])}}  # without axes_in_* lists
    new = {"joints": {"j": {**_entry([0, 1, 0], [0.01, 0.0, 0.0]), "axes_in_parent": [[0, 1, 0]]}}}
    assert summary(compare_joints(old, new))["entries"] == 2


def test_nothing_in_common_is_an_error(tmp_path):
    from click.testing import CliRunner

    from kinid.cli.main import cli

    report, truth = tmp_path / "report.json", tmp_path / "truth.json"
    report.write_text('{"joints": {}}')
    truth.write_text('{"joints": {}}')
    result = CliRunner().invoke(cli, ["evaluate", "--report", str(report), "--truth", str(truth)])
    assert result.exit_code != 0
    assert "nothing to compare" in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
