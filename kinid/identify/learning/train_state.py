"""The autoencoder stage's settings and what it reports and resumes from.

:class:`TrainSettings` configures the stage; :class:`HistoryRow` and :class:`TrainOutcome` are what
it reports.

:class:`LoopState` is the training loop's state between epochs; :meth:`LoopState.as_dict` is what
:meth:`kinid.identify.learning.training.Trainer.run` hands to its ``checkpoint`` callback (plain
tensors
and numbers, references rather than copies) and :meth:`LoopState.from_dict` reads it back.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from kinid.identify.metrics import DEFAULT_POS_SCALE, DEFAULT_ROT_SCALE

__all__ = [
    "DEFAULT_EPOCHS",
    "PLATEAU_PATIENCE",
    "REFINED_MAX_STEPS",
    "capped_epochs",
    "cosine_factor",
    "HistoryRow",
    "LoopState",
    "TrainOutcome",
    "TrainSettings",
]

DEFAULT_EPOCHS = 300
"""Epochs of an autoencoder stage when none are given (the reference's setting)."""
PLATEAU_PATIENCE = 5
"""Evaluations without progress that end an autoencoder stage a refinement follows."""
REFINED_MAX_STEPS = 200
"""Adam steps an autoencoder stage a refinement follows takes at most (rounded up to epochs)."""


@dataclass
class TrainSettings:
    """Settings of the autoencoder stage.

    Attributes:
        epochs: Passes over the training frames; None means :data:`DEFAULT_EPOCHS` (an
            identification run with refinement uses :data:`kinid.identify.config.REFINED_EPOCHS`).
        time_budget: Wall-clock seconds after which training stops, or None.
        batch_size: Frames per Adam step.
        lr: Adam learning rate of the encoder (and regularizer) parameters.
        geometry_lr: Adam learning rate of the geometry (axes in radians-ish, points in metres).
        final_lr_fraction: The cosine schedule ends at this fraction of the learning rates.
        eval_every: Evaluate the validation frames every this many epochs (0: automatic, about
            50 evaluations per run).
        grad_clip: Largest gradient norm (per parameter set) before clipping.
        pos_scale: Position residual scale in metres (1 mm by default).
        rot_scale: Rotation residual scale in radians (1 degree by default).
        restore_best: Restore the state with the lowest validation loss at the end.
        plateau_patience: Stop (reason ``plateau``) when this many evaluations in a row have not
            lowered the best validation loss by ``plateau_tolerance`` (a fraction); 0 never
            stops early, None is automatic (:meth:`kinid.identify.config.IdentifyConfig.resolved`:
            :data:`PLATEAU_PATIENCE` before a refinement, else 0).
        plateau_tolerance: See ``plateau_patience``.
        max_steps: Cap the epochs at the fewest that take this many Adam steps (a budget that
            does not grow with the recording: a long recording has more steps per epoch); 0 or
            None: no cap (:meth:`kinid.identify.config.IdentifyConfig.resolved` sets
            :data:`REFINED_MAX_STEPS` before a refinement).
    """

    epochs: int | None = None
    time_budget: float | None = None
    batch_size: int = 256
    lr: float = 1e-3
    geometry_lr: float = 1e-3
    final_lr_fraction: float = 0.01
    eval_every: int = 0
    grad_clip: float = 1e3
    pos_scale: float = DEFAULT_POS_SCALE
    rot_scale: float = DEFAULT_ROT_SCALE
    restore_best: bool = True
    plateau_patience: int | None = None
    max_steps: int | None = None
    plateau_tolerance: float = 0.01


@dataclass
class HistoryRow:
    """One evaluation of the training run (a row of ``history.csv``)."""

    epoch: int
    step: int
    time_s: float
    lr: float
    train_loss: float
    val_loss: float
    train_mse: float
    val_mse: float
    val_pos_rmse_mm: float
    val_rot_rmse_deg: float

    def as_dict(self) -> dict:
        """The row as a plain dict."""
        return asdict(self)


@dataclass
class TrainOutcome:
    """What the stage did.

    Attributes:
        history: One row per evaluation.
        best_epoch: Epoch of the restored state.
        stop_reason: ``epochs``, ``plateau``, ``time budget``, ``interrupted`` or ``diverged``.
        backoffs: Non-finite steps that were recovered from.
        seconds: Wall time of the stage.
    """

    history: list[HistoryRow] = field(default_factory=list)
    best_epoch: int = 0
    stop_reason: str = "epochs"
    backoffs: int = 0
    seconds: float = 0.0


@dataclass
class LoopState:
    """The training loop's state between epochs.

    Attributes:
        epoch: Epochs done.
        step: Adam steps done.
        factor: The learning-rate factor of the last step (schedule times back-off).
        backoff: The back-off factor (halved at every non-finite step).
        best_loss: The lowest validation loss so far.
        best_state: The modules' state with that loss.
        good_state: ``(modules' state, optimizer state)`` of the last finite evaluation.
        last_eval: Elapsed seconds at the last evaluation.
        elapsed: Seconds spent before this run of the loop (a resumed run's earlier time).
    """

    epoch: int = 0
    step: int = 0
    factor: float = 1.0
    backoff: float = 1.0
    best_loss: float = math.inf
    best_state: dict | None = None
    good_state: tuple = (None, None)
    last_eval: float = 0.0
    elapsed: float = 0.0

    def as_dict(self, outcome: TrainOutcome, optimizer: dict, elapsed: float) -> dict:
        """The state at an epoch boundary with ``outcome`` and the ``optimizer``'s state dict."""
        return {
            "epoch": self.epoch,
            "step": self.step,
            "factor": self.factor,
            "backoff": self.backoff,
            "best_loss": self.best_loss,
            "best_state": self.best_state,
            "good_modules": self.good_state[0],
            "good_optimizer": self.good_state[1],
            "optimizer": optimizer,
            "last_eval": self.last_eval,
            "elapsed": elapsed,
            "history": [row.as_dict() for row in outcome.history],
            "best_epoch": outcome.best_epoch,
            "stop_reason": outcome.stop_reason,
            "backoffs": outcome.backoffs,
        }

    @classmethod
    def from_dict(cls, state: dict) -> tuple[LoopState, TrainOutcome]:
        """The loop state and outcome of :meth:`as_dict`.

        The optimizer's state, ``state["optimizer"]``, is for the caller to load.
        """
        loop = cls(
            epoch=int(state["epoch"]),
            step=int(state["step"]),
            factor=float(state["factor"]),
            backoff=float(state["backoff"]),
            best_loss=float(state["best_loss"]),
            best_state=state["best_state"],
            good_state=(state["good_modules"], state["good_optimizer"]),
            last_eval=float(state["last_eval"]),
            elapsed=float(state["elapsed"]),
        )
        outcome = TrainOutcome(
            history=[HistoryRow(**row) for row in state["history"]],
            best_epoch=int(state["best_epoch"]),
            stop_reason=str(state["stop_reason"]),
            backoffs=int(state["backoffs"]),
        )
        return loop, outcome


def capped_epochs(epochs: int, frames: int, batch_size: int, max_steps: int | None) -> int:
    """``epochs``, or fewer: the fewest epochs of ``frames`` that take ``max_steps`` steps."""
    if not max_steps or frames <= 0:
        return epochs
    per_epoch = math.ceil(frames / batch_size)
    return min(epochs, max(1, math.ceil(max_steps / per_epoch)))


def cosine_factor(fraction: float, final: float) -> float:
    """The learning-rate factor of a cosine schedule at ``fraction`` of the run: 1 → ``final``."""
    return final + (1.0 - final) * (0.5 * (1.0 + math.cos(math.pi * fraction)))
