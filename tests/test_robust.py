"""Data that is wrong the way real data is wrong: kinid survives it or refuses it."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import kinid
from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix
from kinid.identify.learning.training import TrainSettings
from kinid.identify.run import IdentifyConfig, identify
from kinid.recording.recording import Recording
from kinid.tools.evaluate import compare_joints, summary
from kinid.tools.simulate import perturb

from .conftest import REPO

CONFIG = dict(warmup_epochs=5, train=TrainSettings(epochs=10))


def _knee(frames=1500, dropout=0.0, seed=3):
    true = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, truth, _ = kinid.simulate(
        true, frames, seed=seed, tracker_offsets=True, dropout=dropout
    )
    return recording, truth


def _start():
    return perturb(kinid.load_robot(REPO / "models" / "knee_1dof.urdf"), 5.0, 3.0, seed=1)


def _errors(recording, truth, **config):
    run = identify(_start(), recording, IdentifyConfig(**{**CONFIG, **config}))
    return summary(compare_joints(run.report, truth)), run


@pytest.fixture(scope="module")
def clean():
    recording, truth = _knee()
    errors, _ = _errors(recording, truth)
    return recording, truth, errors


def _corrupt(recording: Recording, share: float, seed: int = 0):
    """Replace ``share`` of the tibia poses by wrong ones (a swapped or flipped cluster)."""
    rng = np.random.default_rng(seed)
    poses = {name: pose.copy() for name, pose in recording.poses.items()}
    frames = rng.choice(recording.n_frames, int(share * recording.n_frames), replace=False)
    for frame in frames:
        wrong = np.eye(4)
        wrong[:3, :3] = np_quat_to_matrix(np_axis_angle_quat(rng.normal(size=3), 0.6))
        wrong[:3, 3] = rng.normal(scale=0.03, size=3)
        poses["tibia"][frame] = poses["tibia"][frame] @ wrong
    return Recording(poses, recording.time), np.sort(frames)


def test_outlier_frames_are_left_out_and_reported(clean):
    recording, truth, clean_errors = clean
    corrupted, frames = _corrupt(recording, 0.03)
    errors, run = _errors(corrupted, truth)
    # close to the clean case: the wrong poses carry no weight in the refinement
    assert errors["max_axis_deg"] < 2.0 * clean_errors["max_axis_deg"] + 0.05
    assert errors["max_line_mm"] < 2.0 * clean_errors["max_line_mm"] + 0.1
    outliers = run.report["refinement"]["outlier_frames"]
    refined = set(run.refinement.frames.tolist())
    expected = {int(f) for f in frames if f in refined}
    found = set(outliers["frames"]) if outliers["count"] <= 200 else None
    assert outliers["per_body"]["tibia"] == outliers["count"]
    assert len(expected - found) <= 0.05 * len(expected) and len(found - expected) <= 3


def test_without_the_robust_refinement_the_same_frames_spoil_the_axis(clean, monkeypatch):
    """Plain least squares is pulled far off; Huber weights alone halve the damage."""
    recording, truth, clean_errors = clean
    corrupted, _ = _corrupt(recording, 0.03)
    rejected, _ = _errors(corrupted, truth)
    plain, run = _errors(corrupted, truth, robust=False)
    assert plain["max_axis_deg"] > 5.0 * clean_errors["max_axis_deg"]
    assert plain["max_line_mm"] > 5.0 * clean_errors["max_line_mm"]
    assert run.report["refinement"]["outlier_frames"]["count"] == 0
    monkeypatch.setattr(sys.modules["kinid.identify.stages.refine"], "REJECT_OUTLIERS", 0.0)
    huber, _ = _errors(corrupted, truth)
    assert rejected["max_axis_deg"] < huber["max_axis_deg"] < plain["max_axis_deg"]


def test_long_dropouts_and_thirty_percent_missing_frames_are_survived(clean):
    _, _, clean_errors = clean
    recording, truth = _knee(dropout=0.3)
    poses = {name: pose.copy() for name, pose in recording.poses.items()}
    poses["tibia"][200:500] = np.nan  # one long stretch without the tibia
    recording = Recording(poses, recording.time)
    assert recording.missing_fraction() > 0.3
    errors, run = _errors(recording, truth)
    assert errors["max_axis_deg"] < 3.0 * clean_errors["max_axis_deg"] + 0.05
    assert errors["max_line_mm"] < 3.0 * clean_errors["max_line_mm"] + 0.1
    assert np.isnan(run.angles[300]).all()  # no femur-only guesses where the tibia is missing


def test_non_uniform_sampling_is_survived(clean):
    recording, truth, clean_errors = clean
    rng = np.random.default_rng(5)
    jitter = np.cumsum(rng.uniform(0.5, 1.5, size=recording.n_frames)) * 0.01
    jittered = Recording(recording.poses, jitter)
    assert not jittered.sampling().uniform
    errors, _ = _errors(jittered, truth)
    assert errors["max_axis_deg"] < 1.5 * clean_errors["max_axis_deg"] + 0.02
