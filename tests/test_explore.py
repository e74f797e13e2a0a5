"""Exploring the optima of a tracked pair with several hinges (kinid.identify.start.explore).

A 3-hinge knee (flexion, varus, rotation between femur and tibia) whose model file has the
flexion and varus axes swapped: the functional start puts the data's flexion axis on the varus
hinge (the closest in the file), and the refinement ends on a wrong chain with a fit almost as
good. The exploration restarts with each hinge on the functional axis and keeps the right one.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from kinid.cli.main import cli
from kinid.identify.start.explore import _widen
from kinid.identify.start.restarts import starts
from kinid.identify.uncertainty.diagnostics import identifiability
from kinid.tools.evaluate import compare_joints

from .conftest import StopOnce

REPO = Path(__file__).resolve().parents[1]
FAST = ["--epochs", "3", "--warmup-epochs", "2", "--refit-epochs", "2", "-q"]


@pytest.fixture(scope="module")
def swapped_knee(tmp_path_factory):
    """A simulated 3-hinge knee recording and a start file with flexion and varus swapped."""
    work = tmp_path_factory.mktemp("swapped")
    text = (REPO / "models" / "knee_3dof.xml").read_text()
    flexion, varus = 'axis="0.03 0.998 0.05"', 'axis="1 0.02 -0.03"'
    swapped = text.replace(flexion, "@F").replace(varus, flexion).replace("@F", varus)
    assert swapped != text
    (work / "swapped.xml").write_text(swapped)
    args = ["simulate", "--robot", str(REPO / "models" / "knee_3dof.xml"), "--out"]
    args += [str(work / "sim"), "--frames", "900", "--noise-mm", "0.5", "--noise-deg", "0.2"]
    args += ["--tracker-offsets", "--track", "femur,tibia", "--seed", "3"]
    done = CliRunner().invoke(cli, args)
    assert done.exit_code == 0, done.output
    return work


def _identify(work: Path, name: str, *extra: str) -> dict:
    out = work / name
    args = [
        "identify",
        "--robot",
        str(work / "swapped.xml"),
        "--data",
        str(work / "sim" / "data.npz"),
    ]
    done = CliRunner().invoke(cli, [*args, "--out", str(out), "--force", *FAST, *extra])
    assert done.exit_code == 0, done.output
    report = json.loads((out / "report.json").read_text())
    truth = json.loads((work / "sim" / "truth.json").read_text())
    flexion = compare_joints(report, truth)["knee_flexion"]["parent"]
    return {"report": report, "flexion_deg": flexion["axis_deg"]}


def test_without_exploration_the_swapped_file_lands_on_a_wrong_chain(swapped_knee):
    found = _identify(swapped_knee, "plain", "--no-explore")
    assert found["flexion_deg"] > 30.0  # the varus hinge took the flexion axis
    assert found["report"]["exploration"] is None


def test_the_exploration_finds_the_right_chain_and_says_so(swapped_knee):
    found = _identify(swapped_knee, "explored")
    assert found["flexion_deg"] < 5.0
    exploration = found["report"]["exploration"]
    assert exploration["starts"] == 6  # 3 hinges × 2 senses
    assert exploration["distinct_optima"] >= 2
    assert "knee_flexion on the functional axis" in exploration["kept"]
    own = next(o for o in exploration["optima"] if o["start"] == "the run's own start")
    assert not own["kept"] and own["delta_chi2"] > 0 and "knee_flexion" in own["disagreement"]


def test_starts_list_every_other_line_and_sense():
    guess = {"pairs": {"tibia": {"hinges": ["a", "b", "c"], "line": 1}, "femur": {}}}
    listed = [(s.child, s.line, s.sense) for s in starts(guess)]
    assert (("tibia", 1, 1.0)) not in listed and len(listed) == 5
    assert ("tibia", 1, -1.0) in listed and ("tibia", 0, 1.0) in listed
    assert starts({"pairs": {"tibia": {"hinges": ["a"], "line": 0}}}) == []
    # no dominant hinge: the default kept the file's geometry, every line is a start
    assert len(starts({"pairs": {"tibia": {"hinges": ["a", "b"]}}})) == 4


def test_an_ambiguous_optimum_widens_the_std_and_names_the_cause():
    std = {
        "knee_rotation": {
            "axis_in_child_deg": 2.0,
            "point_in_child_mm": 1.0,
            "axes_in_child_deg": [2.0],
            "points_in_child_mm": [1.0],
            "axis_in_parent_deg": math.inf,
        }
    }
    _widen(std, {"knee_rotation": {"child": {"axis_deg": 6.0, "line_mm": 3.0}}})
    entry = std["knee_rotation"]
    assert entry["axis_in_child_deg"] == pytest.approx(math.hypot(2.0, 6.0))
    assert entry["axes_in_child_deg"][0] == pytest.approx(math.hypot(2.0, 6.0))
    assert entry["point_in_child_mm"] == pytest.approx(math.hypot(1.0, 3.0))
    assert entry["axis_in_parent_deg"] == math.inf
    cause = "another optimum (x) fits within the noise (Δχ² 1.2) with it elsewhere"
    verdict = identifiability({"axis_in_child_deg": 0.5, "point_in_child_mm": 0.2}, {}, cause)
    assert verdict.startswith("poorly determined") and cause in verdict
    assert identifiability({"axis_in_child_deg": 0.5, "point_in_child_mm": 0.2}) == (
        "well determined"
    )
    assert np.isfinite(entry["axis_in_child_deg"])


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_the_terminal_says_what_the_exploration_found(swapped_knee):
    out = swapped_knee / "terminal"
    args = ["identify", "--robot", str(swapped_knee / "swapped.xml"), "--data"]
    args += [str(swapped_knee / "sim" / "data.npz"), "--out", str(out), "--force"]
    done = CliRunner().invoke(cli, [*args, *FAST[:-1]])
    assert done.exit_code == 0, done.output
    line = next(x for x in done.output.splitlines() if x.startswith("exploration:"))
    assert "6 starts" in line and "distinct optima" in line and "knee_flexion" in line
    assert "Δχ²" in line and "explore" in done.output  # and its stage time


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_a_run_stopped_before_the_exploration_resumes_to_the_same_result(swapped_knee):
    """The exploration restarts from ``start_state``, which the checkpoint keeps."""
    import kinid
    from kinid.identify.config import IdentifyConfig
    from kinid.identify.learning.training import TrainSettings
    from kinid.identify.run import DEFAULT_STAGES, identify
    from kinid.recording.io import read_recording
    from kinid.runs.checkpoint import Checkpointer

    at = [stage.name for stage in DEFAULT_STAGES].index("explore")
    stages = (*DEFAULT_STAGES[:at], StopOnce(), *DEFAULT_STAGES[at:])
    config = IdentifyConfig(warmup_epochs=2, refit_epochs=2, train=TrainSettings(epochs=3))
    recording = read_recording(swapped_knee / "sim" / "data.npz")
    robot = swapped_knee / "swapped.xml"
    reference = identify(kinid.load_robot(robot), recording, config, stages=stages)
    out = swapped_knee / "stopped"
    with pytest.raises(KeyboardInterrupt):
        checkpoint = Checkpointer(out, every=0)
        identify(kinid.load_robot(robot), recording, config, stages=stages, checkpoint=checkpoint)
    checkpoint = Checkpointer.open(out)
    assert checkpoint.saved == "after the refine stage"
    run = identify(kinid.load_robot(robot), recording, config, stages=stages, checkpoint=checkpoint)
    found, expected = run.report["exploration"], reference.report["exploration"]
    assert found["kept"] == expected["kept"] and "knee_flexion" in found["kept"]
    assert [o["cost"] for o in found["optima"]] == [o["cost"] for o in expected["optima"]]
    assert run.report["joints"] == reference.report["joints"]
