"""The autoencoder stage: schedule, best state, time budget, interruption, divergence."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import kinid
from kinid.identify.learning.regularizer import Regularizer
from kinid.identify.learning.train_state import capped_epochs
from kinid.identify.learning.training import Trainer, TrainSettings
from kinid.identify.run import IdentifyConfig, identify
from kinid.tools.simulate import simulate

from .conftest import REPO


@pytest.fixture(scope="module")
def recording():
    rec, _, _ = simulate(kinid.load_robot(REPO / "models" / "knee_1dof.urdf"), 600, seed=0)
    return rec


def _prepared(recording, **train):
    config = IdentifyConfig(warmup_epochs=0, train=TrainSettings(epochs=0))
    run = identify(kinid.load_robot(REPO / "models" / "knee_1dof.urdf"), recording, config)
    settings = TrainSettings(**train)
    trainer = Trainer(
        run.chain,
        run.encoder,
        run.regularizer,
        run.dataset,
        run.geometry,
        settings,
        torch.Generator().manual_seed(0),
    )
    return run, trainer


def test_history_and_cosine_schedule(recording):
    _, trainer = _prepared(recording, epochs=10, eval_every=1, lr=1e-3, final_lr_fraction=0.01)
    outcome = trainer.run()
    assert [row.epoch for row in outcome.history] == list(range(1, 11))
    lrs = [row.lr for row in outcome.history]
    assert lrs == sorted(lrs, reverse=True) and lrs[-1] < 0.1 * lrs[0]
    assert outcome.history[-1].train_loss < outcome.history[0].train_loss
    assert outcome.stop_reason == "epochs"


def test_time_budget_stops_early(recording):
    _, trainer = _prepared(recording, epochs=100000, time_budget=0.5)
    outcome = trainer.run()
    assert outcome.stop_reason == "time budget" and outcome.history[-1].epoch < 100000


def test_interrupt_keeps_the_best_state(recording):
    _, trainer = _prepared(recording, epochs=50, eval_every=1)
    calls = []

    def progress(row):
        calls.append(row)
        if len(calls) == 3:
            raise KeyboardInterrupt

    outcome = trainer.run(progress)
    assert outcome.stop_reason == "interrupted" and len(outcome.history) == 3


class _Exploding(Regularizer):
    """Makes the loss NaN from the fifth step on."""

    name = "exploding"

    def __init__(self, weight=None, **options):
        super().__init__(weight, **options)
        self.steps = 0

    def penalty(self, latent, context):
        self.steps += 1
        return latent.mean.sum() * (math.nan if self.steps > 5 else 0.0)


def test_divergence_backs_off_then_stops_with_finite_parameters(recording):
    run, _ = _prepared(recording)
    run.regularizer = _Exploding(1.0)
    trainer = Trainer(
        run.chain,
        run.encoder,
        run.regularizer,
        run.dataset,
        run.geometry,
        TrainSettings(epochs=5, eval_every=1),
        torch.Generator().manual_seed(0),
    )
    outcome = trainer.run()
    assert outcome.stop_reason == "diverged" and outcome.backoffs > 0
    for param in [*run.chain.parameters(), *run.encoder.parameters()]:
        assert torch.isfinite(param).all()
    assert np.isfinite(trainer.evaluate()["val"]["loss"])


def test_a_plateau_of_the_validation_loss_ends_the_stage(recording):
    # a learning rate that moves nothing: every evaluation repeats the first one
    _, trainer = _prepared(
        recording, epochs=40, eval_every=1, lr=1e-30, geometry_lr=1e-30, plateau_patience=3
    )
    outcome = trainer.run()
    assert outcome.stop_reason == "plateau"
    assert [row.epoch for row in outcome.history] == [1, 2, 3, 4]


def test_patience_zero_never_stops_early(recording):
    _, trainer = _prepared(
        recording, epochs=8, eval_every=1, lr=1e-30, geometry_lr=1e-30, plateau_patience=0
    )
    outcome = trainer.run()
    assert outcome.stop_reason == "epochs" and len(outcome.history) == 8


@pytest.mark.parametrize(
    ("options", "patience", "epochs", "warmup"),
    [
        ({}, 5, 20, 10),
        ({"refine": False}, 0, 300, 20),
        ({"plateau_patience": 2, "warmup_epochs": 3}, 2, 20, 3),
    ],
)
def test_the_defaults_stop_on_a_plateau_only_before_a_refinement(options, patience, epochs, warmup):
    resolved = IdentifyConfig.from_options(options).resolved()
    assert resolved.train.plateau_patience == patience
    assert resolved.train.epochs == epochs
    assert resolved.warmup_epochs == warmup
    assert resolved.resolved() == resolved


@pytest.mark.parametrize(
    ("epochs", "frames", "batch", "max_steps", "expected"),
    [
        (20, 4500, 256, 200, 12),  # 18 steps an epoch: 12 epochs reach 200 steps
        (20, 1350, 256, 200, 20),  # 6 steps an epoch: the epochs end first
        (20, 4500, 256, 0, 20),
        (20, 4500, 256, None, 20),
        (20, 10, 256, 1, 1),
    ],
)
def test_a_step_budget_caps_the_epochs(epochs, frames, batch, max_steps, expected):
    assert capped_epochs(epochs, frames, batch, max_steps) == expected


def test_the_trainer_stops_at_the_epoch_that_exhausts_its_step_budget(recording):
    run, trainer = _prepared(recording, epochs=10, max_steps=10, batch_size=64, eval_every=1)
    per_epoch = math.ceil(len(run.dataset.train_frames) / 64)
    outcome = trainer.run()
    assert outcome.history[-1].epoch == math.ceil(10 / per_epoch) < 10
    assert outcome.history[-1].step >= 10
