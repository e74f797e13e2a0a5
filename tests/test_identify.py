"""The identification run end to end on synthetic data with a known truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import kinid
from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix
from kinid.identify.learning.training import TrainSettings
from kinid.identify.run import DEFAULT_STAGES, IdentifyConfig, identify
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.tools.simulate import simulate

from .conftest import REPO
from .conftest import tilted_knee as _tilted_knee


def _axis_error_deg(truth: dict, report: dict, joint: str, side: str) -> float:
    a = np.array(truth["joints"][joint][f"axis_in_{side}"])
    b = np.array(report["joints"][joint][f"axis_in_{side}"])
    return math.degrees(math.acos(min(1.0, abs(float(a @ b)))))


def _line_distance_mm(truth: dict, report: dict, joint: str, side: str) -> float:
    point = np.array(truth["joints"][joint][f"point_in_{side}"])
    on_line = np.array(report["joints"][joint][f"point_in_{side}"])
    axis = np.array(report["joints"][joint][f"axis_in_{side}"])
    d = point - on_line
    return 1e3 * float(np.linalg.norm(d - (d @ axis) * axis))


@pytest.fixture(scope="module")
def knee_recording():
    true = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, truth, _ = simulate(true, 5000, noise_mm=0.5, noise_deg=0.2, seed=3)
    return recording, truth


@pytest.mark.slow  # fast counterpart: test_regularizer_runs.py
@pytest.mark.parametrize("reg", ["ae", "ica", "vae"])
def test_knee_axis_recovered_within_one_degree(knee_recording, reg):
    """The acceptance case: 5000 frames, 0.5 mm / 0.2° noise, start axis 8° off."""
    recording, truth = knee_recording
    start = _tilted_knee(8.0)
    assert (
        _axis_error_deg(
            truth,
            {"joints": joint_geometry(start, {"femur": "femur", "tibia": "tibia"})},
            "knee_flexion",
            "parent",
        )
        > 7.9
    )
    config = IdentifyConfig(
        reg=reg, seed=1, init="file", warmup_epochs=10, train=TrainSettings(epochs=50)
    )
    run = identify(start, recording, config)
    for side in ("parent", "child"):
        assert _axis_error_deg(truth, run.report, "knee_flexion", side) < 1.0
        assert _line_distance_mm(truth, run.report, "knee_flexion", side) < 1.0
    metrics = run.report["metrics"]
    # the noise floor: 0.5 mm per axis → 0.87 mm, 0.2° per axis → 0.35° (plus encoder error)
    assert 0.8 < metrics["val_pos_rmse_mm"] < 5.0
    assert 0.3 < metrics["val_rot_rmse_deg"] < 2.0
    assert metrics["val_mse"] < 0.1 * run.report["start_metrics"]["val_mse"]
    assert run.report["data"]["anchor"] == "femur"
    assert run.report["config"]["reg"] == reg


@pytest.mark.slow  # fast counterpart: test_encoders.py
def test_direct_encoder_recovers_the_axis(knee_recording):
    recording, truth = knee_recording
    config = IdentifyConfig(encoder="direct", seed=0, train=TrainSettings(epochs=40))
    run = identify(_tilted_knee(8.0), recording.select(np.arange(2000)), config)
    assert _axis_error_deg(truth, run.report, "knee_flexion", "parent") < 1.0
    assert run.warmup.history == []  # warm-started by inverse kinematics, no warm-up epochs
    assert np.isfinite(run.angles).all()


def test_same_seed_same_result_different_seed_differs(knee_recording):
    recording, _ = knee_recording
    small = recording.select(np.arange(600))

    def angles(seed):
        config = IdentifyConfig(seed=seed, warmup_epochs=1, train=TrainSettings(epochs=2))
        return identify(_tilted_knee(8.0), small, config).angles

    first = angles(5)
    assert np.array_equal(first, angles(5))
    assert not np.array_equal(first, angles(6))


def test_missing_frames_are_masked_not_dropped(knee_recording):
    recording, _ = knee_recording
    small = recording.select(np.arange(800))
    small.poses["tibia"][100:150] = np.nan  # tibia lost: frames unusable (only the anchor left)
    small.poses["femur"][300:310] = np.nan  # anchor lost: unusable
    config = IdentifyConfig(warmup_epochs=1, train=TrainSettings(epochs=1))
    run = identify(_tilted_knee(8.0), small, config)
    assert run.report["data"]["unusable_frames"] == 60
    assert np.isnan(run.angles[100:150]).all() and np.isnan(run.angles[300:310]).all()
    assert np.isfinite(np.delete(run.angles, np.r_[100:150, 300:310], axis=0)).all()
    assert np.isfinite(run.report["metrics"]["val_mse"])


def test_pipeline_stages_are_replaceable(knee_recording):
    recording, _ = knee_recording
    seen = []

    class Marker:
        name = "marker"
        rerun_on_resume = False

        def run(self, run):
            seen.append(run.chain.anchor_name)

    stages = (*DEFAULT_STAGES[:1], Marker(), *DEFAULT_STAGES[1:])
    config = IdentifyConfig(warmup_epochs=0, train=TrainSettings(epochs=0))
    run = identify(_tilted_knee(8.0), recording.select(np.arange(300)), config, stages=stages)
    assert seen == ["femur"] and "marker" in run.timing


def test_registered_chain_learns_the_world_registration():
    """Only the tibia is tracked: the femur is the world up to a learnable registration."""
    true = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, truth, _ = simulate(
        true, 1500, noise_mm=0.0, noise_deg=0.0, seed=2, track=["tibia"], root_motion=False
    )
    start = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    config = IdentifyConfig(warmup_epochs=0, train=TrainSettings(epochs=0))
    run = identify(start, recording, config)
    assert run.chain.anchor is None and run.report["registration"] is not None
    joint = run.report["joints"]["knee_flexion"]
    assert joint["parent_frame"] == "world" and joint["child_frame"] == "tibia"
    # at the true geometry, the encoder-free check: IK reproduces the data exactly
    from kinid.identify.refinement.ik import solve_ik

    batch = run.dataset.batch(run.dataset.val_frames)
    q = solve_ik(run.chain, batch, run.model.qpos0())
    pred = run.chain(q, batch.anchor)
    assert torch.allclose(pred, batch.world, atol=1e-9)


def test_config_validation():
    for config in (
        IdentifyConfig(val_fraction=1.0),
        IdentifyConfig(val_fraction=-0.1),
        IdentifyConfig(device="tpu"),
        IdentifyConfig(reg_weight=-1.0),
        IdentifyConfig(train=TrainSettings(batch_size=0)),
        IdentifyConfig(train=TrainSettings(lr=0.0)),
        IdentifyConfig(train=TrainSettings(time_budget=0.0)),
    ):
        with pytest.raises(kinid.ConfigError):
            config.validate()


def test_unknown_plugin_names_list_the_available(knee_recording):
    recording, _ = knee_recording
    with pytest.raises(kinid.UnknownNameError, match="available: ae, ica, smooth, vae"):
        identify(_tilted_knee(0.0), recording, IdentifyConfig(reg="nope"))
    with pytest.raises(kinid.UnknownNameError, match="direct, mlp"):
        identify(_tilted_knee(0.0), recording, IdentifyConfig(encoder="nope"))
    with pytest.raises(kinid.ConfigError, match="unknown option 'width'"):
        identify(_tilted_knee(0.0), recording, IdentifyConfig(encoder_options={"width": "3"}))


def test_functional_start_finds_a_knee_whose_trackers_are_far_from_the_model(knee_recording):
    """Clusters 15 cm and 40° away from the segment frames: the file start is hopeless."""
    recording, truth = knee_recording
    from kinid.recording.recording import Recording

    offset = np.eye(4)
    offset[:3, :3] = np_quat_to_matrix(np_axis_angle_quat(np.array([1.0, 1.0, 0.0]), 0.7))
    offset[:3, 3] = [0.05, 0.1, 0.1]
    moved = Recording(
        {"femur": recording.poses["femur"] @ offset, "tibia": recording.poses["tibia"] @ offset},
        recording.time,
    ).select(np.arange(2000))
    config = IdentifyConfig(seed=0, warmup_epochs=10, train=TrainSettings(epochs=20))
    run = identify(_tilted_knee(8.0), moved, config)
    guess = run.report["initial_guess"]
    pair = guess["pairs"]["tibia"]
    assert guess["method"] == "functional" and pair["joint"] == "knee_flexion"
    assert pair["axis_planarity"] > 0.99
    assert run.report["start_metrics"]["val_pos_rmse_mm"] < 5.0
    assert run.report["metrics"]["val_pos_rmse_mm"] < 3.0
    # the axis in the tibia cluster's frame: the true axis seen through the cluster offset
    true_axis = offset[:3, :3].T @ np.array(truth["joints"]["knee_flexion"]["axis_in_child"])
    found = np.array(run.report["joints"]["knee_flexion"]["axis_in_child"])
    assert np.degrees(np.arccos(min(1.0, abs(float(true_axis @ found))))) < 1.0
    with pytest.raises(kinid.ConfigError, match="--init must be one of"):
        IdentifyConfig(init="magic").validate()


def test_a_recording_in_millimetres_fed_as_metres_is_refused(knee_recording):
    recording, _ = knee_recording
    from kinid.recording.recording import Recording

    scaled = {}
    for name, pose in recording.poses.items():
        pose = pose.copy()
        pose[:, :3, 3] *= 1000.0  # millimetre numbers read as metres
        scaled[name] = pose
    wrong = Recording(scaled, recording.time, source="take.npz").select(np.arange(500))
    with pytest.raises(kinid.DataError, match="look like millimetres: pass --units mm"):
        identify(_tilted_knee(0.0), wrong, IdentifyConfig(train=TrainSettings(epochs=0)))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_identify_on_cuda_matches_the_cpu(knee_recording):
    recording, _ = knee_recording
    recording = recording.select(np.arange(1500))
    results = []
    for device in ("cpu", "cuda"):
        config = IdentifyConfig(device=device, warmup_epochs=3, train=TrainSettings(epochs=5))
        run = identify(_tilted_knee(5.0), recording, config)
        results.append(run.report["joints"]["knee_flexion"])
    cpu, gpu = results
    axis_cpu, axis_gpu = np.array(cpu["axis_in_parent"]), np.array(gpu["axis_in_parent"])
    assert np.degrees(np.arccos(min(1.0, float(axis_cpu @ axis_gpu)))) < 0.05
    assert np.allclose(cpu["point_in_parent"], gpu["point_in_parent"], atol=1e-4)
