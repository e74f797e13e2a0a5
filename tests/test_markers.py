"""Skin markers as points on their segments: the C3D marker reader, the binding, identify."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import DataError, UnknownNameError
from kinid.geometry import np_nearest_rotation
from kinid.identify.config import IdentifyConfig
from kinid.identify.markers import bind_markers, marker_layout
from kinid.identify.stages.initial_guess import InitialGuessStage
from kinid.identify.stages.prepare import PrepareStage
from kinid.identify.stages.refine import frame_unknowns, refinement_report
from kinid.model import kernel
from kinid.recording.formats.c3d import read_c3d_markers

REPO = Path(__file__).resolve().parents[1]
KNEE = REPO / "models" / "knee_1dof.urdf"
sys.path.insert(0, str(REPO / "benchmarks"))
bench = importlib.import_module("bench_markers")
identify = importlib.import_module("kinid.identify.run").identify


@pytest.fixture(scope="module")
def knee_markers():
    pytest.importorskip("ezc3d")
    return bench.simulate_markers(kinid.load_robot(KNEE), ["femur", "tibia"], 800, seed=2)


def test_the_c3d_marker_reader_keeps_frames_with_one_or_two_visible_markers(knee_markers, tmp_path):
    recording, _ = knee_markers
    path = tmp_path / "walk.c3d"
    bench.write_c3d(recording, path)
    back = read_c3d_markers(path)
    assert back.meta["format"] == "c3d-markers" and not back.poses
    assert list(back.points) == list(recording.points)
    for name, track in recording.points.items():
        np.testing.assert_allclose(back.points[name], track, atol=1e-6, equal_nan=True)
    tibia = np.stack([back.points[f"tibia:M{k}"] for k in range(1, 5)], axis=1)
    visible = np.isfinite(tibia[..., 0]).sum(axis=1)
    assert ((visible == 1) | (visible == 2)).any()  # frames a cluster fit would lose
    assert kinid.read_recording(path, format="c3d-markers").points.keys() == back.points.keys()


def test_a_marker_on_a_segment_the_model_lacks_is_refused_in_one_line(tmp_path):
    track = np.random.default_rng(0).normal(size=(30, 3))
    recording = kinid.Recording.from_arrays({}, points={"shin:T1": track}, source="w.trc")
    with pytest.raises(UnknownNameError, match=r"marker 'shin:T1'.*available: femur, tibia"):
        bind_markers(kinid.load_robot(KNEE), recording)


def test_markers_alone_need_three_non_collinear_per_segment(knee_markers):
    recording, _ = knee_markers
    two = {n: p for n, p in recording.points.items() if n not in ("tibia:M3", "tibia:M4")}
    with pytest.raises(DataError, match=r"segment 'tibia' has 2 marker\(s\) \(tibia:M1, tibia:M2"):
        bind_markers(kinid.load_robot(KNEE), kinid.Recording.from_arrays({}, points=two))
    line = {f"tibia:L{k}": np.tile([0.0, 0.0, 0.01 * k], (40, 1)) for k in range(3)}
    line.update({n: p[:40] for n, p in recording.points.items() if n.startswith("femur")})
    with pytest.raises(DataError, match="segment 'tibia' has no 3 non-collinear markers"):
        bind_markers(kinid.load_robot(KNEE), kinid.Recording.from_arrays({}, points=line))


def test_the_layout_fit_recovers_the_markers_up_to_a_rigid_motion(knee_markers):
    recording, truth = knee_markers
    track = np.stack([recording.points[f"femur:M{k}"] for k in range(1, 5)], axis=1)
    layout, poses = marker_layout(track)
    fit = bench._kabsch(layout, truth["markers"]["femur"])
    moved = layout @ fit[:3, :3].T + fit[:3, 3]
    assert np.abs(moved - truth["markers"]["femur"]).max() < 2e-4  # 0.2 mm from 0.5 mm noise
    assert np.isfinite(poses[:, 0, 0]).mean() > 0.7


@pytest.fixture(scope="module")
def marker_run(knee_markers):
    recording, _ = knee_markers
    return identify(kinid.load_robot(KNEE), recording, IdentifyConfig(seed=0))


@pytest.mark.slow
def test_a_marker_only_knee_runs_end_to_end_anchored_by_the_femur_markers(marker_run):
    anchor = marker_run.recording.meta["marker_anchor"]
    assert anchor["segment"] == "femur" and len(anchor["markers"]) == 4
    tibia = [b for b in marker_run.chain.bodies if b.startswith("tibia__")]
    assert tibia == [f"tibia__M{k}" for k in range(1, 5)]
    assert marker_run.chain.anchor_name == "femur"


def test_the_marker_start_puts_the_knee_axis_on_the_markers_functional_axis(knee_markers):
    recording, truth = knee_markers
    stages = (PrepareStage(), InitialGuessStage())
    run = identify(kinid.load_robot(KNEE), recording, IdentifyConfig(seed=0), stages=stages)
    assert run.initial_guess["pairs"]["tibia"]["joint"] == "knee_flexion"
    layouts = {"femur": np.asarray(run.recording.meta["marker_anchor"]["layout"])}
    errors = bench.line_errors(run, kinid.load_robot(KNEE), truth, layouts)
    axis_deg, line_mm = errors["knee_flexion"]
    assert axis_deg < 3.0 and line_mm < 5.0  # the points were at the tibia's origin: 49° off
    model = run.model
    places = [model.frame_transforms[model.frame_names.index(f"tibia__M{k}")] for k in (1, 2)]
    assert all(np.linalg.norm(p.matrix()[:3, 3]) > 0.005 for p in places)  # off the origin


@pytest.mark.slow
def test_a_marker_only_knee_finds_the_axis(marker_run, knee_markers):
    _, truth = knee_markers
    layouts = {"femur": np.asarray(marker_run.recording.meta["marker_anchor"]["layout"])}
    errors = bench.line_errors(marker_run, kinid.load_robot(KNEE), truth, layouts)
    axis_deg, line_mm = errors["knee_flexion"]
    assert axis_deg < 3.0 and line_mm < 5.0  # 15° off with the femur's rigid fit taken as exact


@pytest.mark.slow
def test_the_refined_root_poses_are_nearer_the_truth_than_their_rigid_fit(marker_run, knee_markers):
    _, truth = knee_markers
    outcome = marker_run.refinement
    assert outcome.root is not None and outcome.root.shape == (len(outcome.frames), 6)
    batch = marker_run.dataset.batch(outcome.frames)
    fitted = kernel.homogeneous(batch.anchor).numpy()
    refined = kernel.homogeneous(frame_unknowns(marker_run).anchor_poses(batch, outcome.root))
    world = truth["world"]["femur"][np.asarray(outcome.frames)]
    relative = np.linalg.inv(world) @ fitted  # the layout's frame on the femur, and the fit noise
    offset = np.eye(4)
    offset[:3, :3] = np_nearest_rotation(relative[:, :3, :3].mean(0))
    offset[:3, 3] = relative[:, :3, 3].mean(0)
    true = world @ offset

    def rms_deg(poses: np.ndarray) -> float:
        delta = np.swapaxes(poses[:, :3, :3], 1, 2) @ true[:, :3, :3]
        cos = np.clip((np.trace(delta, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        return float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))

    fit_error, refined_error = rms_deg(fitted), rms_deg(refined.numpy())
    assert fit_error > 0.5 and refined_error < 0.3 * fit_error
    moved = refinement_report(marker_run)["root_pose"]
    assert moved["segment"] == "femur" and moved["rotation_rms_deg"] > 0.5 * fit_error


def test_points_refused_on_the_command_line_write_nothing(knee_markers, tmp_path):
    recording, _ = knee_markers
    one = {
        "tibia:M1": recording.points["tibia:M1"],
        **{n: p for n, p in recording.points.items() if n.startswith("femur")},
    }
    data = tmp_path / "few.trc"
    kinid.write_recording(kinid.Recording.from_arrays({}, recording.time, points=one), data)
    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli, ["identify", "--robot", str(KNEE), "--data", str(data), "--out", str(out)]
    )
    assert result.exit_code != 0 and "segment 'tibia' has 1 marker(s)" in result.output
    lines = result.output.strip().splitlines()  # the data summary, then the one-line error
    assert "segment 'tibia'" in lines[-1] and "Traceback" not in result.output
    assert not out.exists()


def test_map_puts_several_bare_markers_on_one_segment(knee_markers, tmp_path):
    recording, _ = knee_markers
    short = {"femur": "FEM", "tibia": "TIB"}
    bare = {}
    for name, track in recording.points.items():
        segment, marker = name.split(":")
        bare[short[segment] + marker[1:]] = track[:300]
    data = tmp_path / "bare.trc"
    kinid.write_recording(kinid.Recording.from_arrays({}, recording.time[:300], points=bare), data)
    mapping = {name: "femur" if name.startswith("FEM") else "tibia" for name in bare}
    read = kinid.read_recording(data, mapping=mapping)
    assert sorted(read.points) == sorted(f"{mapping[n]}:{n}" for n in bare)
    out = tmp_path / "run"
    args = ["identify", "--robot", str(KNEE), "--data", str(data), "--out", str(out)]
    pairs = ",".join(f"{name}={segment}" for name, segment in mapping.items())
    result = CliRunner().invoke(cli, [*args, "--map", pairs, "--epochs", "2", "--no-refine"])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "report.json").read_text())
    assert sorted(report["data"]["bodies"]) == ["femur", *(f"tibia__TIB{k}" for k in range(1, 5))]


def test_map_keeps_one_point_and_pose_bodies_as_named():
    track = np.zeros((5, 3))
    recording = kinid.Recording.from_arrays(
        {"F": np.tile(np.eye(4), (5, 1, 1))}, points={"tip": track, "T1": track, "T2": track}
    )
    renamed = recording.rename({"F": "femur", "tip": "distal", "T1": "tibia", "T2": "tibia"})
    assert list(renamed.poses) == ["femur"]
    assert sorted(renamed.points) == ["distal", "tibia:T1", "tibia:T2"]
