"""The :class:`Stage` protocol, and what several stages share (fitting the encoder alone)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from kinid.identify.chain import TrackedChain
from kinid.identify.config import REFINED_WARMUP_STEPS
from kinid.identify.learning.training import HistoryRow, Trainer, TrainOutcome

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["Stage", "fit_encoder", "forward_progress", "world_from_model"]


class Stage(Protocol):
    """One step of an identification run."""

    name: str
    """The stage's name (in ``timing``, checkpoint labels and progress)."""
    rerun_on_resume: bool
    """True: a resumed run runs the stage again even when it had finished before the
    interruption (``prepare`` does, to rebuild the run's structure); it must then be deterministic
    and leave the saved state to the checkpoint."""

    def run(self, run: IdentifyRun) -> None:
        """Update ``run`` in place."""


def forward_progress(run: IdentifyRun, label: str) -> Callable[[HistoryRow], None] | None:
    """The trainer's progress callback: the run's ``progress`` with the stage ``label``."""
    if run.progress is None:
        return None
    return lambda row: run.progress(label, row)


def fit_encoder(run: IdentifyRun, label: str, final_lr_fraction: float) -> TrainOutcome:
    """Train only the encoder (geometry frozen) for the run's warm-up epochs.

    Before a refinement they are capped at :data:`kinid.identify.config.REFINED_WARMUP_STEPS`
    Adam steps.
    """
    epochs = run.config.warmup_epochs
    settings = replace(
        run.config.train,
        epochs=epochs,
        max_steps=REFINED_WARMUP_STEPS if run.config.refine else 0,
        plateau_patience=0,
        eval_every=epochs,
        time_budget=None,
        final_lr_fraction=final_lr_fraction,
        restore_best=False,
    )
    trainer = Trainer(
        run.chain, run.encoder, run.regularizer, run.dataset, [], settings, run.generator
    )
    # a checkpointed run is resumable: Ctrl-C stops it instead of ending the warm-up early
    return trainer.run(forward_progress(run, label), stop_on_interrupt=run.checkpoint is None)


def world_from_model(chain: TrackedChain) -> np.ndarray | None:
    """The chain's registration as a ``(4, 4)`` matrix (float64), or None without one."""
    registration = chain.world_from_model()
    if registration is None:
        return None
    out = np.eye(4)
    out[:3] = registration.detach().cpu().double().numpy()
    return out
