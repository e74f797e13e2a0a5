"""Robot calibration: joint readings with offsets, point-tracked bodies, folding, exports, CLI."""

from __future__ import annotations

import copy
import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import DataError
from kinid.identify.chain import TrackedChain
from kinid.identify.config import IdentifyConfig
from kinid.identify.readings import JointReadings
from kinid.recording.io import write_recording
from kinid.runs.outputs import write_run
from kinid.tools.calibration_sim import joint_space_samples, simulate_calibration
from kinid.tools.evaluate import compare_joints
from kinid.tools.simulate import perturb

identify = importlib.import_module("kinid.identify.run").identify

REPO = Path(__file__).resolve().parents[1]
ARM = REPO / "models" / "arm_6dof.urdf"
FAST = {"refine_iterations": 30}


def _arm() -> kinid.KinematicModel:
    return kinid.load_robot(ARM)


def _predicted(run, readings: np.ndarray, body: str) -> np.ndarray:
    """The run's predicted positions of ``body`` at raw ``readings`` (a registered chain)."""
    readings_t = torch.tensor(readings)
    with torch.no_grad():
        pred = run.chain(torch.zeros_like(readings_t), None, readings_t)
    return pred[:, run.chain.bodies.index(body), :, 3].double().numpy()


def _true_positions(truth_model, truth: dict, q: np.ndarray, body: str) -> np.ndarray:
    with torch.no_grad():
        world = truth_model(torch.tensor(q), frames=[body])[body].double().numpy()
    return (truth["registration"] @ world @ truth["tracker"])[:, :3, 3]


@pytest.mark.parametrize("measure", ["pose", "point"])
def test_a_calibration_finds_the_true_joint_lines_and_predicts_new_poses(measure: str) -> None:
    """Start at the file, truth tilted 0.5° and moved 2 mm, offsets up to 1°: the joint lines at
    the raw zero within 4 reported std of the truth, and held-out poses predicted from raw
    readings to a fraction of the noise."""
    nominal = _arm()
    truth_model = perturb(nominal, 0.5, 2.0, seed=3)
    noise = {"pose": 0.2, "point": 0.05}[measure]
    recording, truth = simulate_calibration(
        truth_model, "flange", 200, measure=measure, noise_mm=noise, noise_deg=0.05, seed=5
    )
    run = identify(nominal, recording, IdentifyConfig(**FAST))
    assert run.initial_guess["method"] == "readings"
    assert run.outcome.stop_reason == "every coordinate measured"
    # a minimal parametrisation of 6 hinges: 4 per line, plus the flange pose (or point)
    assert run.report["joint_readings"]["base_parameters"] == 24 + (6 if measure == "pose" else 3)
    errors = compare_joints(run.report, {"joints": truth["joints"]})
    for name in nominal.joint_names:
        entry = run.report["joints"][name]
        assert entry["identifiability"] == "well determined", (name, entry["identifiability"])
        angle, distance = errors[name]["parent"]["axis_deg"], errors[name]["parent"]["line_mm"]
        std = entry["std"]
        assert angle < 4 * std["axis_in_parent_deg"] + 1e-6, (name, angle, std)
        assert distance < 4 * std["point_in_parent_mm"] + 1e-6, (name, distance, std)
        assert angle < 0.2 and distance < 0.5
    q = joint_space_samples(truth_model, 100, np.random.default_rng(9))
    gap = _predicted(run, q - truth["offsets"], "flange") - _true_positions(
        truth_model, truth, q, "flange"
    )
    assert 1e3 * np.sqrt(np.mean(np.sum(gap**2, axis=1))) < noise
    metrics = run.report["metrics"]
    assert metrics["val_pos_rmse_mm"] < 1.3 * math.sqrt(3) * noise
    if measure == "point":
        assert math.isnan(metrics["val_rot_rmse_deg"])  # no rotation is measured
        assert "child_frame" in run.report["joints"]["joint6"]
        assert run.report["joints"]["joint6"]["child_frame"] is None  # a point is no frame


def test_offsets_are_recovered_where_the_geometry_is_known() -> None:
    """With the joints' geometry known (only offsets, trackers and the registration learned),
    offsets 2-5 come out within 4 std; offset 1 trades with the registration and offset 6 with
    the flange's tracker (a turn about the first and the last axis), and they say so."""
    nominal = _arm()
    recording, truth = simulate_calibration(nominal, "flange", 200, noise_mm=0.2, seed=2)
    config = IdentifyConfig(learn=("joint_offsets", "tracker_offsets", "registration"), **FAST)
    run = identify(_arm(), recording, config)
    readings = run.report["joint_readings"]["coordinates"]
    assert readings["joint1"]["offset_gauge_dependent"]
    assert "registration" in readings["joint1"]["offset_trades_with"]
    assert readings["joint6"]["offset_trades_with"] == ["tracker flange"]
    for k, name in enumerate(nominal.joint_names[1:5], start=1):
        entry = readings[name]
        assert not entry.get("offset_gauge_dependent"), (name, entry)
        error = abs(entry["offset_deg"] - math.degrees(truth["offsets"][k]))
        assert error < 4 * entry["offset_std_deg"] and error < 0.02, (name, error, entry)


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_partial_readings_leave_the_rest_to_the_encoder() -> None:
    """A finger with two of its four joints read: the read columns of the angles are the
    readings plus their offsets; the others are the encoder's, and the model fits the data."""
    model = kinid.load_robot(REPO / "models" / "finger_4dof.urdf")
    recording, _, q = kinid.simulate(model, 250, noise_mm=0.1, noise_deg=0.05, seed=1)
    names = model.joint_names
    offset = math.radians(2.0)
    readings = {names[0]: q[:, 0] - offset, names[2]: q[:, 2] + offset}
    readings[names[2]][::7] = np.nan  # missing readings: those frames' angle is the encoder's
    read = kinid.Recording.from_arrays(recording.poses, recording.time, joints=readings)
    config = IdentifyConfig.from_options(
        {"epochs": 2, "warmup_epochs": 1, "explore": False, "refine_iterations": 20}
    )
    run = identify(model, read, config)
    assert run.outcome.stop_reason != "every coordinate measured"
    coordinates = run.report["joint_readings"]["coordinates"]
    assert sorted(coordinates) == sorted([names[0], names[2]])
    assert coordinates[names[2]]["frames_read"] == pytest.approx(1 - 1 / 7, abs=0.01)
    usable = run.dataset.usable
    for column, name in ((0, names[0]), (2, names[2])):
        there = usable & ~np.isnan(readings[name])
        expected = readings[name][there] + math.radians(coordinates[name]["offset_deg"])
        if coordinates[name].get("folded"):
            expected = readings[name][there]
        np.testing.assert_allclose(run.angles[there, column], expected, atol=1e-9)
    assert run.report["metrics"]["val_ik_pos_rmse_mm"] < 0.5  # the model's own fit


def test_folding_keeps_every_prediction_and_the_export_takes_raw_readings(tmp_path) -> None:
    """The exported URDF and MJCF, fed the raw readings, give the calibrated model's poses;
    the URDF's joints keep the file's axes (the corrections are in the origins)."""
    nominal = _arm()
    truth_model = perturb(nominal, 0.5, 2.0, seed=4)
    recording, truth = simulate_calibration(truth_model, "flange", 150, noise_mm=0.2, seed=4)
    run = identify(nominal, recording, IdentifyConfig(**FAST))
    folded = run.report["gauge"]["readings_folded"]
    assert all(entry["folded"] for entry in folded.values())
    assert torch.count_nonzero(run.chain.readings.offset.detach()) == 0
    write_run(run, tmp_path / "run")
    raw = joint_space_samples(nominal, 20, np.random.default_rng(1))
    with torch.no_grad():
        expected = run.model(torch.tensor(raw), frames=["flange"])["flange"].double().numpy()
    for name in ("identified.urdf", "identified.xml"):
        exported = kinid.load_robot(tmp_path / "run" / name)
        with torch.no_grad():
            got = exported(torch.tensor(raw), frames=["flange"])["flange"].double().numpy()
        np.testing.assert_allclose(got, expected, atol=1e-9)
        for joint in nominal.joint_names:  # the file's axes and pivots, unchanged
            np.testing.assert_allclose(
                exported.joint(joint).lines()[0].axis,
                nominal.joint(joint).lines()[0].axis,
                atol=1e-9,
            )
    result = CliRunner().invoke(cli, ["show", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    assert "differences from" in result.output and "link2: origin moved" in result.output
    assert "joint2: offset" in result.output
    report_path = tmp_path / "run" / "report.json"
    report = json.loads(report_path.read_text())
    report["model"] = {"source": None}  # a run on a model built in code: no diff, no error
    report_path.write_text(json.dumps(report))
    result = CliRunner().invoke(cli, ["show", str(tmp_path / "run")])
    assert result.exit_code == 0 and "differences" not in result.output, result.output
    for damaged in ("{", "[1, 2]"):
        report_path.write_text(damaged)
        result = CliRunner().invoke(cli, ["show", str(tmp_path / "run")])
        assert result.exit_code != 0 and "report.json" in result.output, result.output
        assert "Traceback" not in result.output


@pytest.mark.parametrize("noise", [0.2, 0.05])
def test_a_static_base_is_a_body_of_a_registered_chain(noise: float) -> None:
    """A tracked robot base that does not move: not the anchor (whose noise would reach every
    prediction), a measured body of a registered chain. Measured precisely, it fits to the noise
    from the start while the flange is millimetres off: the robust weights take each body's own
    median, or every flange pair would be left out as an outlier."""
    nominal = _arm()
    recording, _ = simulate_calibration(
        perturb(nominal, 0.5, 2.0, seed=4),
        "flange",
        150,
        noise_mm=noise,
        noise_deg=noise / 2,
        base_tracked=True,
        seed=1,
    )
    run = identify(nominal, recording, IdentifyConfig(**FAST))
    assert run.chain.anchor is None and run.chain.static_root == "base_link"
    assert run.report["refinement"]["downweighted_pairs"] < 0.2
    assert run.report["metrics"]["val_pos_rmse_mm"] < 1.3 * math.sqrt(3) * noise


def test_joint_readings_gradients_match_finite_differences() -> None:
    readings = JointReadings([0, 2], ["a", "c"], 3, learn_scale=True)
    with torch.no_grad():
        readings.offset.copy_(torch.tensor([0.1, -0.2]))
        readings.scale.copy_(torch.tensor([1.01, 0.98]))
    raw = torch.tensor([[0.3, float("nan"), -0.5], [float("nan"), 0.1, 0.7]], dtype=torch.float64)
    q = torch.randn(2, 3, dtype=torch.float64, requires_grad=True)

    def apply(q_, offset, scale):
        return torch.func.functional_call(readings, {"offset": offset, "scale": scale}, (q_, raw))

    offset = readings.offset.detach().clone().requires_grad_(True)
    scale = readings.scale.detach().clone().requires_grad_(True)
    assert torch.autograd.gradcheck(apply, (q, offset, scale))
    out = apply(q, offset, scale).detach()
    assert out[0, 0] == pytest.approx(1.01 * 0.3 + 0.1) and out[0, 1] == q[0, 1]
    assert out[1, 0] == q[1, 0]  # a missing reading: the coordinate is q's


def test_recordings_carry_points_and_joint_readings_through_every_writer(tmp_path) -> None:
    poses = np.tile(np.eye(4), (6, 1, 1))
    points = np.random.default_rng(0).normal(size=(6, 3))
    points[2] = np.nan
    readings = np.linspace(0.0, 0.5, 6)
    readings[4] = np.nan
    recording = kinid.Recording.from_arrays(
        {"base": poses}, np.arange(6.0), points={"reflector": points}, joints={"j1": readings}
    )
    assert recording.bodies == ["base", "reflector"]
    for name in ("r.npz", "r.csv"):
        write_recording(recording, tmp_path / name)
        back = kinid.read_recording(tmp_path / name)
        np.testing.assert_array_equal(back.points["reflector"], points)
        np.testing.assert_array_equal(back.joints["j1"], readings)
    mapped = kinid.read_recording(tmp_path / "r.npz", mapping={"j1": "joint1", "reflector": "f"})
    assert list(mapped.joints) == ["joint1"] and list(mapped.points) == ["f"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"points": {"p": np.zeros((4, 2))}}, r"body 'p'.*shape \(frames, 3\)"),
        ({"points": {"a": np.zeros((4, 3))}}, r"body 'a'.*both as a pose and as a point"),
        ({"points": {"p": np.full((4, 3), np.nan)}}, "never measured"),
        ({"joints": {"j": np.zeros((4, 2))}}, r"joint reading 'j'.*shape \(frames,\)"),
        ({"joints": {"j": np.array([0.0, np.inf, 0, 0])}}, "frame 1: the reading is infinite"),
        ({"joints": {"j": np.zeros(3)}}, "joint reading 'j'.*has 3 frames but other"),
        ({"joints": {"j": np.full(4, np.nan)}}, "never read"),
    ],
)
def test_bad_points_and_readings_are_refused_naming_them(kwargs, message) -> None:
    with pytest.raises(DataError, match=message):
        kinid.Recording.from_arrays({"a": np.tile(np.eye(4), (4, 1, 1))}, **kwargs)


def test_a_reading_of_a_coordinate_the_model_lacks_is_left_out_naming_it() -> None:
    recording, _ = simulate_calibration(_arm(), "flange", 40, seed=0)
    renamed = recording.rename({"joint3": "elbow"})
    chain = TrackedChain(_arm(), renamed.bodies, readings=list(renamed.joints))
    assert chain.readings.names == ["joint1", "joint2", "joint4", "joint5", "joint6"]
    assert chain.readings_left_out == {"elbow": "not in the model"}


def test_identify_on_the_command_line_reports_the_readings(tmp_path) -> None:
    nominal = _arm()
    recording, _ = simulate_calibration(perturb(nominal, 0.5, 2.0), "flange", 120, seed=1)
    data = tmp_path / "cal.npz"
    write_recording(recording, data)
    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli, ["identify", "--robot", str(ARM), "--data", str(data), "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert "joint readings, q = scale * reading + offset" in result.output
    assert "joint1: offset" in result.output and "folded into the joint origin" in result.output
    report = json.loads((out / "report.json").read_text())
    assert set(report["joint_readings"]["coordinates"]) == set(nominal.joint_names)
    angles = (out / "angles.csv").read_text().splitlines()
    first = dict(zip(angles[0].split(","), angles[1].split(","), strict=True))
    assert float(first["joint2"]) == pytest.approx(recording.joints["joint2"][0], abs=1e-12)


def test_points_alone_without_readings_are_refused_before_anything_is_written(tmp_path) -> None:
    recording, _ = simulate_calibration(_arm(), "flange", 60, measure="point", seed=0)
    bare = kinid.Recording.from_arrays({}, recording.time, points=recording.points)
    data = tmp_path / "points.npz"
    write_recording(bare, data)
    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli, ["identify", "--robot", str(ARM), "--data", str(data), "--out", str(out)]
    )
    assert result.exit_code != 0 and "by position only (flange)" in result.output
    assert "Traceback" not in result.output and not out.exists()


def test_the_same_data_without_readings_is_not_determined() -> None:
    """The readings are what make an arm tracked at its flange identifiable."""
    nominal = _arm()
    recording, _ = simulate_calibration(nominal, "flange", 150, seed=3)
    bare = kinid.Recording.from_arrays(recording.poses, recording.time)
    config = IdentifyConfig.from_options(
        {"epochs": 2, "warmup_epochs": 1, "explore": False, "refine_iterations": 5}
    )
    run = identify(copy.deepcopy(nominal), bare, config)
    verdicts = [e["identifiability"] for e in run.report["joints"].values()]
    assert all(v.startswith("not determined") for v in verdicts), verdicts


SLIDE_ARM = """<robot name="slide_arm">
  <link name="base"/><link name="column"/><link name="carriage"/><link name="tool"/>
  <joint name="turn" type="revolute"><parent link="base"/><child link="column"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="lift" type="prismatic"><parent link="column"/><child link="carriage"/>
    <origin xyz="0.2 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.4" effort="1" velocity="1"/>
  </joint>
  <joint name="wrist" type="revolute"><parent link="carriage"/><child link="tool"/>
    <origin xyz="0.3 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def test_a_read_slide_and_learned_scales_fold_and_are_found(tmp_path) -> None:
    """A slide's offset folds into its origin like a hinge's; with --reading-scale, an encoder
    whose scale is 1 % off is found within 4 std (and the scale stays in the reading's map)."""
    path = tmp_path / "slide_arm.urdf"
    path.write_text(SLIDE_ARM)
    nominal = kinid.load_robot(path)
    truth_model = perturb(nominal, 0.5, 2.0, seed=2)
    recording, truth = simulate_calibration(truth_model, "tool", 300, noise_mm=0.1, seed=3)
    lift = nominal.joint_names.index("lift")
    q = truth["q"][:, lift]
    joints = dict(recording.joints)
    joints["lift"] = (q - truth["offsets"][lift]) / 1.01  # reads 1 % short
    scaled = kinid.Recording.from_arrays(recording.poses, recording.time, joints=joints)
    run = identify(nominal, scaled, IdentifyConfig(reading_scale=True, **FAST))
    entry = run.report["joint_readings"]["coordinates"]["lift"]
    assert entry["folded"] and "offset_mm" in entry
    assert abs(entry["scale"] - 1.01) < 4 * entry["scale_std"] and abs(entry["scale"] - 1.01) < 1e-3
    np.testing.assert_allclose(run.model.joint("lift").lines()[0].axis, [0.0, 0.0, 1.0], atol=1e-12)
    assert run.report["metrics"]["val_pos_rmse_mm"] < 1.3 * math.sqrt(3) * 0.1


def test_a_point_tracked_segment_beside_pose_tracked_ones() -> None:
    """A finger whose fingertip is measured by one marker only (no readings): the analytic start
    leaves that pair alone, the model fits the marker (its angles by IK), and the rotation error
    leaves the marker out."""
    model = kinid.load_robot(REPO / "models" / "finger_4dof.urdf")
    recording, _, _ = kinid.simulate(model, 200, noise_mm=0.1, noise_deg=0.05, seed=2)
    tip = recording.bodies[-1]
    poses = {name: pose for name, pose in recording.poses.items() if name != tip}
    points = {tip: recording.poses[tip][:, :3, 3]}
    mixed = kinid.Recording.from_arrays(poses, recording.time, points=points)
    config = IdentifyConfig.from_options(
        {"epochs": 2, "warmup_epochs": 1, "explore": False, "refine_iterations": 20}
    )
    run = identify(model, mixed, config)
    assert run.chain.points == [tip]
    assert tip not in run.initial_guess.get("pairs", {})
    assert run.report["metrics"]["val_ik_pos_rmse_mm"] < 0.6  # the model's own fit
    assert math.isnan(run.report["metrics"]["per_body"][tip]["val"]["rot_rmse_deg"])


def test_evaluate_scores_every_line_of_a_calibration(tmp_path) -> None:
    """With every coordinate read, no joint angle is free: kinid evaluate counts every line."""
    nominal = _arm()
    truth_model = perturb(nominal, 0.5, 2.0, seed=2)
    recording, truth = simulate_calibration(truth_model, "flange", 150, noise_mm=0.2, seed=2)
    run = identify(nominal, recording, IdentifyConfig(**FAST))
    errors = compare_joints(run.report, {"joints": truth["joints"]})
    counted = [side for sides in errors.values() for side in sides.values() if side is not None]
    assert len(counted) == 12  # six joints, in the instrument's and the flange's frames
    assert max(side["axis_deg"] for side in counted) < 0.2


def test_frames_the_refinement_took_back_are_reported_after_the_gauge_polish(monkeypatch):
    """With readings the refinement is polished in the closest-to-start gauge; the frames its
    first round took back are still counted in the report."""
    stage = importlib.import_module("kinid.identify.stages.refine")
    first_refine, calls = stage.refine, []

    def losing_a_stretch(chain, params, batch, q, settings):
        if not calls:  # the encoder lost the unread coordinate's angles of a stretch
            q = q.clone()
            q[100:120, 1] += 2.5
        angles, outcome = first_refine(chain, params, batch, q, settings)
        calls.append(outcome.rescued_frames)
        return angles, outcome

    monkeypatch.setattr(stage, "refine", losing_a_stretch)  # the closest-to-start polish
    monkeypatch.setattr(  # the stage's first refinement, through refine_frames
        importlib.import_module("kinid.identify.refinement.root_pose"), "refine", losing_a_stretch
    )
    model = kinid.load_robot(REPO / "models" / "finger_4dof.urdf")
    recording, _, q = kinid.simulate(model, 250, noise_mm=0.1, noise_deg=0.05, seed=1)
    names, offset = model.joint_names, math.radians(2.0)
    readings = {names[0]: q[:, 0] - offset, names[2]: q[:, 2] + offset}
    read = kinid.Recording.from_arrays(recording.poses, recording.time, joints=readings)
    options = {"epochs": 2, "warmup_epochs": 1, "explore": False, "refine_iterations": 20}
    run = importlib.import_module("kinid.identify.run").identify(
        model, read, IdentifyConfig.from_options(options)
    )
    assert calls[0] > 0 and len(calls) > 1  # taken back, then polished
    assert run.report["refinement"]["rescued_frames"] == sum(calls)
