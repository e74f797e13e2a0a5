"""Levenberg-Marquardt refinement of geometry and angles."""

from __future__ import annotations

import numpy as np
import torch

import kinid
from kinid.evaluate import compare_joints, summary
from kinid.identify import IdentifyConfig, identify
from kinid.refine import refine
from kinid.simulate import perturb
from kinid.training import TrainSettings, encode_frames

from .conftest import REPO


def _start_and_data(noise_mm=0.5, noise_deg=0.2):
    true = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, truth, q = kinid.simulate(
        true, 1500, noise_mm=noise_mm, noise_deg=noise_deg, seed=3, tracker_offsets=True
    )
    return perturb(true, 3.0, 3.0, seed=1), recording, truth, q


def test_noise_free_data_is_reproduced_exactly_from_a_perturbed_start():
    start, recording, truth, _ = _start_and_data(0.0, 0.0)
    config = IdentifyConfig(init="functional", warmup_epochs=5, train=TrainSettings(epochs=0))
    run = identify(start, recording, config)
    dataset = run.dataset
    batch = dataset.batch(dataset.train_frames)
    q0, _ = encode_frames(run.encoder, run.chain, dataset, dataset.train_frames)
    q, outcome = refine(run.chain, run.geometry, batch, q0)
    assert outcome.converged and outcome.cost_end < 1e-12 * max(outcome.cost_start, 1.0)
    pred = run.chain(q, batch.anchor)
    assert torch.allclose(pred, batch.world, atol=1e-8)
    tracked = dict(zip(run.chain.bodies, run.chain.trackers, strict=True))
    report = {"joints": kinid.report.joint_geometry(run.model, tracked)}
    total = summary(compare_joints(report, truth))
    assert total["max_axis_deg"] < 1e-6 and total["max_line_mm"] < 1e-6


def test_refine_stage_runs_in_identify_and_is_reported():
    start, recording, truth, _ = _start_and_data()
    config = IdentifyConfig(refine=True, warmup_epochs=5, train=TrainSettings(epochs=3))
    run = identify(start, recording, config)
    info = run.report["refinement"]
    assert info["iterations"] >= 1 and info["cost_end"] <= info["cost_start"]
    total = summary(compare_joints(run.report, truth))
    assert total["max_axis_deg"] < 0.5 and total["max_line_mm"] < 0.5
    assert np.isfinite(run.report["metrics"]["val_mse"])
    plain = identify(
        perturb(kinid.load_robot(REPO / "models" / "knee_1dof.urdf"), 3.0, 3.0, seed=1),
        recording,
        IdentifyConfig(warmup_epochs=5, train=TrainSettings(epochs=3)),
    )
    assert plain.report["refinement"] is None
