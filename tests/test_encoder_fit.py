"""The encoder fitted alone to known coordinates, and the run's refit to the refined angles."""

from __future__ import annotations

import copy
import math

import numpy as np
import torch

import kinid
from kinid.identify.learning.encoder_fit import fit_encoder_to_angles
from kinid.identify.learning.training import coordinate_scales, encode_frames
from kinid.identify.refinement.ik import solve_ik
from kinid.identify.run import DEFAULT_STAGES, IdentifyConfig, identify
from tests.conftest import KNEE

RUN = {"epochs": 3, "warmup_epochs": 3, "refine_iterations": 20}


def _prepared(short_knee):
    recording, truth = short_knee
    config = IdentifyConfig.from_options({"seed": 0, **RUN})
    return identify(kinid.load_robot(KNEE), recording, config, stages=DEFAULT_STAGES[:1])


def _targets(run):
    """Coordinates of the training frames that are a function of their poses: IK's, shifted."""
    frames = run.dataset.train_frames
    start = torch.zeros(run.model.n_dof, dtype=torch.float64)
    return frames, solve_ik(run.chain, run.dataset.batch(frames), start) + 0.2


def test_the_fit_learns_the_targets_and_repeats_bit_for_bit(short_knee):
    run = _prepared(short_knee)
    frames, targets = _targets(run)
    scales = coordinate_scales(run.model, 1e-3, math.radians(0.25))
    before, _ = encode_frames(run.encoder, run.chain, run.dataset, frames)
    fitted = []
    for _ in range(2):
        encoder = copy.deepcopy(run.encoder)
        fit = fit_encoder_to_angles(
            encoder,
            run.dataset,
            frames,
            targets,
            scales,
            15,
            torch.Generator().manual_seed(1),
        )
        after, _ = encode_frames(encoder, run.chain, run.dataset, frames)
        fitted.append(after)
    assert fit.epochs == 15 and fit.skipped == 0
    assert fit.steps == 15 * math.ceil(len(frames) / 256)
    error_before = float(((before - targets) / scales).square().mean())
    error_after = float(((fitted[0] - targets) / scales).square().mean())
    assert error_after < 0.05 * error_before
    assert math.isclose(fit.loss, error_after, rel_tol=0.5)
    assert torch.equal(fitted[0], fitted[1])


def test_no_epochs_or_no_frames_leave_the_encoder_alone(short_knee):
    run = _prepared(short_knee)
    frames, targets = _targets(run)
    scales = torch.ones(1, dtype=torch.float64)
    state = copy.deepcopy(run.encoder.state_dict())
    generator = torch.Generator().manual_seed(0)
    for epochs, rows in ((0, frames), (5, frames[:0])):
        fit = fit_encoder_to_angles(
            run.encoder, run.dataset, rows, targets[: len(rows)], scales, epochs, generator
        )
        assert fit.steps == 0 and math.isnan(fit.loss)
    for key, value in run.encoder.state_dict().items():
        assert torch.equal(value, state[key]), key


def test_non_finite_targets_skip_their_steps(short_knee):
    run = _prepared(short_knee)
    frames, targets = _targets(run)
    targets = targets.clone()
    targets[:] = math.nan
    fit = fit_encoder_to_angles(
        run.encoder,
        run.dataset,
        frames,
        targets,
        torch.ones(1, dtype=torch.float64),
        2,
        torch.Generator().manual_seed(0),
    )
    assert fit.steps == 0 and fit.skipped == 2 * math.ceil(len(frames) / 256)
    q, _ = encode_frames(run.encoder, run.chain, run.dataset, frames)
    assert bool(torch.isfinite(q).all())


def _refined_rms_deg(run) -> float:
    """RMS difference of the encoder's angles from the refined ones, canonical gauge, degrees."""
    frames, fix = run.refinement.frames, run.gauge
    refined = run.refinement.angles.numpy() * fix.scale + fix.offset
    return math.degrees(float(np.sqrt(np.mean((run.angles[frames] - refined) ** 2))))


def test_after_the_refinement_the_encoder_reproduces_the_refined_angles(short_knee):
    recording, _ = short_knee
    runs = {}
    for epochs in (30, 0):
        config = IdentifyConfig.from_options({"seed": 0, "refit_epochs": epochs, **RUN})
        runs[epochs] = identify(kinid.load_robot(KNEE), recording, config)
    refit = runs[30].report["training"]["refit"]
    assert refit["epochs"] == 30 and refit["skipped_steps"] == 0
    assert runs[0].report["training"]["refit"] is None  # 0: the autoencoder's encoder is kept
    fitted, kept = _refined_rms_deg(runs[30]), _refined_rms_deg(runs[0])
    assert fitted < 0.6 and fitted < 0.5 * kept
    assert runs[30].report["metrics"]["val_mse"] < 0.5 * runs[0].report["metrics"]["val_mse"]
