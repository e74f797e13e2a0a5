"""The autoencoder stage: encoder and geometry trained together by Adam on mini-batches.

The learning rate follows a cosine from ``lr`` down to ``lr · final_lr_fraction`` over the run
(epochs or time budget, whichever ends first), which removes most of Adam's late drift. The state
with the lowest validation loss is kept and restored at the end. A non-finite loss or gradient
restores the last good state and halves the learning rate; after a few such back-offs the stage
stops and keeps the best state, never writing NaN parameters.

:meth:`Trainer.run` batches the training frames the way the regularizer asks
(:attr:`kinid.identify.learning.regularizer.Regularizer.batching`): shuffled frames, or shuffled
windows of
consecutive frames whose layout the regularizer finds in its
:class:`~kinid.identify.learning.regularizer.RegularizerContext`. Either way the order comes from
the
generator the caller seeded: one permutation of the frames per epoch, or a phase and one
permutation of the windows (:meth:`kinid.identify.learning.dataset.PoseDataset.train_windows`).

:meth:`Trainer.run` hands its loop state to a ``checkpoint`` callback at every epoch end and
continues from such a state (``resume``), bit for bit (:mod:`kinid.runs.checkpoint`).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import torch
from torch import Tensor

from kinid.errors import ConfigError
from kinid.identify.learning.adam import Adam
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.learning.encoder import Encoder
from kinid.identify.learning.regularizer import (
    Regularizer,
    RegularizerContext,
    mean_squared_residual,
)
from kinid.identify.learning.train_state import DEFAULT_EPOCHS as DEFAULT_EPOCHS
from kinid.identify.learning.train_state import PLATEAU_PATIENCE as PLATEAU_PATIENCE
from kinid.identify.learning.train_state import REFINED_MAX_STEPS as REFINED_MAX_STEPS
from kinid.identify.learning.train_state import HistoryRow as HistoryRow
from kinid.identify.learning.train_state import LoopState, capped_epochs, cosine_factor
from kinid.identify.learning.train_state import TrainOutcome as TrainOutcome
from kinid.identify.learning.train_state import TrainSettings as TrainSettings
from kinid.identify.metrics import (
    pose_residual,
    reported_errors,
)
from kinid.identify.model_view import ModelView

__all__ = [
    "DEFAULT_EPOCHS",
    "TrainSettings",
    "HistoryRow",
    "TrainOutcome",
    "Trainer",
    "encode_frames",
    "coordinate_scales",
]

MAX_BACKOFFS = 6
"""Non-finite steps tolerated (each halves the learning rate) before the stage gives up."""
EVAL_TRAIN_FRAMES = 500
"""Most training frames (evenly spaced) used for the training metrics of the history (they are
only shown: the validation metrics choose the kept state and the plateau)."""


def encode_frames(
    encoder: Encoder, chain, dataset: PoseDataset, frames: np.ndarray, chunk: int = 8192
):
    """Encoded joint coordinates ``(len(frames), n_dof)`` and predicted poses, in chunks."""
    qs, preds = [], []
    device = chain.model.device
    with torch.no_grad():
        for start in range(0, len(frames), chunk):
            batch = dataset.batch(frames[start : start + chunk], device)
            q = chain.joint_values(encoder.infer(batch, chain).mean.detach(), batch.readings)
            qs.append(q)
            preds.append(chain(q, batch.anchor, batch.readings))
    return torch.cat(qs), torch.cat(preds)


def coordinate_scales(model, pos_scale: float, rot_scale: float) -> Tensor:
    """``(n_dof,)`` the residual scale of each coordinate of q: ``rot_scale`` for angles.

    Columns of angular joints (:attr:`kinid.model.joint_type.JointType.angular`) get
    ``rot_scale`` (radians), the others ``pos_scale`` (metres).
    """
    scales = torch.full((model.n_dof,), float(pos_scale), dtype=torch.float64)
    for joint_name, joint in model.joints().items():
        if joint.angular:
            scales[list(model.joint_columns(joint_name))] = float(rot_scale)
    return scales


class Trainer:
    """Runs the autoencoder stage.

    Args:
        chain: The decoder (:class:`kinid.identify.chain.TrackedChain`).
        encoder: The encoder.
        regularizer: The regularizer.
        dataset: The training data.
        geometry: The geometry parameters to learn.
        settings: Stage settings.
        generator: Random generator for batch order (seeded by the caller).

    Raises:
        ConfigError: The regularizer needs time stamps (``needs_time``) and the recording has
            none.
    """

    def __init__(
        self,
        chain,
        encoder: Encoder,
        regularizer: Regularizer,
        dataset: PoseDataset,
        geometry: list[torch.nn.Parameter],
        settings: TrainSettings,
        generator: torch.Generator,
    ) -> None:
        if regularizer.needs_time and dataset.time is None:
            raise ConfigError(
                f"--reg {regularizer.name} needs the recording's time stamps; "
                f"{dataset.recording.source or 'the recording'} has none"
            )
        self.chain = chain
        self.encoder = encoder
        self.regularizer = regularizer
        self.dataset = dataset
        if settings.epochs is None:
            settings = replace(settings, epochs=DEFAULT_EPOCHS)
        epochs = capped_epochs(
            settings.epochs, len(dataset.train_frames), settings.batch_size, settings.max_steps
        )
        settings = replace(settings, epochs=epochs)
        self.settings = settings
        self.generator = generator
        self.device = chain.model.device
        dtype = chain.model.dtype
        self._q_scale = coordinate_scales(chain.model, settings.pos_scale, settings.rot_scale)
        self._q_scale = self._q_scale.to(self.device, dtype)
        self._model_view = ModelView.of_chain(chain)
        net = [p for p in regularizer.parameters() if p.requires_grad]
        enc = [p for p in encoder.parameters() if p.requires_grad]
        groups = []
        if enc:
            lr = encoder.lr or settings.lr
            groups.append({"params": enc, "lr": lr, "base_lr": lr})
        if net:
            groups.append({"params": net, "lr": settings.lr, "base_lr": settings.lr})
        if geometry:
            groups.append(
                {"params": geometry, "lr": settings.geometry_lr, "base_lr": settings.geometry_lr}
            )
        self.params = enc + net + list(geometry)
        self.optimizer = Adam(groups) if groups else None
        self.modules = torch.nn.ModuleList([chain, encoder, regularizer])
        step = max(1, math.ceil(len(dataset.train_frames) / EVAL_TRAIN_FRAMES))
        # (label, frames, their batch) of every evaluation, built once
        self._eval_sets = tuple(
            (label, frames, dataset.batch(frames, self.device))
            for label, frames in (
                ("train", dataset.train_frames[::step]),
                ("val", dataset.val_frames),
            )
        )

    def _scaled(self, pred, batch):
        s = self.settings
        return pose_residual(pred, batch.world, batch.mask, s.pos_scale, s.rot_scale)

    def evaluate(self) -> dict:
        """Training and validation metrics of the current state."""
        self.modules.eval()
        out = {}
        with torch.no_grad():
            for label, frames, batch in self._eval_sets:
                if len(frames) == 0:
                    out[label] = {"loss": float("nan"), "mse": float("nan")}
                    continue
                _, pred = encode_frames(self.encoder, self.chain, self.dataset, frames)
                loss = float(mean_squared_residual(self._scaled(pred, batch), batch.mask))
                errors = reported_errors(
                    pred, batch.world, batch.mask, self.dataset.anchor, self.dataset.points
                )
                out[label] = {**errors, "loss": loss}
        self.modules.train()
        return out

    def _progress(self, epoch: int, elapsed: float) -> float:
        fraction = epoch / max(self.settings.epochs, 1)
        if self.settings.time_budget:
            fraction = max(fraction, elapsed / self.settings.time_budget)
        return min(fraction, 1.0)

    def _set_lr(self, fraction: float, backoff: float) -> float:
        s = self.settings
        factor = cosine_factor(fraction, s.final_lr_fraction) * backoff
        assert self.optimizer is not None
        for group in self.optimizer.param_groups:
            group["lr"] = group["base_lr"] * factor
        return factor

    def run(
        self,
        progress: Callable[[HistoryRow], None] | None = None,
        *,
        checkpoint: Callable[[Callable[[], dict]], None] | None = None,
        resume: dict | None = None,
        stop_on_interrupt: bool = True,
    ) -> TrainOutcome:
        """Train; ``progress`` is called with each history row.

        Args:
            progress: Called with each history row.
            checkpoint: Called at the end of every epoch with a function that returns the loop's
                state (optimizer, epoch, best and last good states, history; plain tensors and
                numbers). The caller decides whether to save it; building it copies nothing.
                The modules' own parameters and the random generators are not in it: the caller
                saves them alongside.
            resume: A state given to ``checkpoint`` by an earlier run of this trainer; training
                continues from it. The modules and generators must already hold the values they
                had when it was taken.
            stop_on_interrupt: A ``KeyboardInterrupt`` ends training cleanly (stop reason
                ``interrupted``) with the best state restored. When False it propagates, leaving
                the modules as they are (the caller resumes from its last checkpoint).
        """
        s = self.settings
        start = time.perf_counter()
        if resume is None:
            loop = LoopState(best_state=copy.deepcopy(self.modules.state_dict()))
            loop.good_state = (loop.best_state, None)
            outcome = TrainOutcome()
        else:
            loop, outcome = self._restore(resume)
        eval_every = s.eval_every or max(1, s.epochs // 50)
        if self.optimizer is None or s.epochs == 0:
            outcome.stop_reason = "nothing to learn" if self.optimizer is None else "epochs"

        def elapsed() -> float:
            return loop.elapsed + time.perf_counter() - start

        try:
            while self.optimizer is not None and loop.epoch < s.epochs:
                began = elapsed()
                if s.time_budget is not None and began >= s.time_budget:
                    outcome.stop_reason = "time budget"
                    break
                for frames in self._epoch():
                    loop.factor = self._set_lr(self._progress(loop.epoch, began), loop.backoff)
                    if not self._step(frames):
                        outcome.backoffs += 1
                        if outcome.backoffs > MAX_BACKOFFS:
                            outcome.stop_reason = "diverged"
                            raise _Stop
                        loop.backoff *= 0.5
                        self.modules.load_state_dict(loop.good_state[0])
                        if loop.good_state[1] is not None:
                            # a copy: the optimizer keeps (and updates) the tensors it is given
                            self.optimizer.load_state_dict(copy.deepcopy(loop.good_state[1]))
                        continue
                    loop.step += 1
                loop.epoch += 1
                now = elapsed()
                budget_left = s.time_budget is not None and now >= s.time_budget
                due = loop.epoch % eval_every == 0 or loop.epoch == s.epochs or budget_left
                if s.time_budget is not None and now - loop.last_eval >= s.time_budget / 50:
                    due = True
                if due:
                    loop.last_eval = now
                    self._evaluate_into(loop, outcome, progress, elapsed)
                    if self._plateaued(outcome):  # a resumed run replays the same epochs
                        outcome.stop_reason = "plateau"
                        break
                if checkpoint is not None:
                    checkpoint(lambda: self._state(loop, outcome, elapsed()))
        except _Stop:
            pass
        except KeyboardInterrupt:
            if not stop_on_interrupt:
                raise
            outcome.stop_reason = "interrupted"
        if s.restore_best or outcome.stop_reason == "diverged":
            self.modules.load_state_dict(loop.best_state)
        outcome.seconds = elapsed()
        return outcome

    def _plateaued(self, outcome: TrainOutcome) -> bool:
        """Whether the last ``plateau_patience`` evaluations left the best loss where it was."""
        patience = self.settings.plateau_patience or 0
        history = outcome.history
        if patience <= 0 or len(history) <= patience:
            return False
        earlier = min(row.val_loss for row in history[:-patience])
        recent = min(row.val_loss for row in history[-patience:])
        if not math.isfinite(earlier):
            return False
        return not recent < earlier * (1.0 - self.settings.plateau_tolerance)

    def _epoch(self) -> list[np.ndarray]:
        """One epoch's batches: ``(b,)`` frame numbers, or ``(w, L)`` for windows."""
        s, reg = self.settings, self.regularizer
        if reg.batching == "frames":
            return self.dataset.train_batches(s.batch_size, self.generator)
        assert reg.window is not None
        return self.dataset.train_windows(reg.window, s.batch_size, self.generator)

    def _step(self, frames: np.ndarray) -> bool:
        """One Adam step on ``frames``; False (no step) on a non-finite loss or gradient.

        ``frames`` is ``(b,)`` frame numbers or ``(w, L)`` windows of them; a batch of windows
        holds the rows window by window and tells the regularizer their layout.
        """
        assert self.optimizer is not None
        windows = None
        if frames.ndim == 2:
            windows = torch.arange(frames.size, device=self.device).view(frames.shape)
            frames = frames.reshape(-1)
        batch = self.dataset.batch(frames, self.device)
        context = RegularizerContext.of_batch(batch, windows, self._q_scale, self._model_view)
        latent = self.encoder(batch)
        q = self.regularizer.sample(latent)
        residual = self._scaled(self.chain(q, batch.anchor, batch.readings), batch)
        loss, _ = self.regularizer.loss(residual, latent, context)
        self.optimizer.zero_grad(set_to_none=True)
        finite = bool(torch.isfinite(loss))
        if finite:
            loss.backward()
            norm = torch.nn.utils.clip_grad_norm_(self.params, self.settings.grad_clip)
            finite = bool(torch.isfinite(norm))
        if finite:
            self.optimizer.step()
        return finite

    def _evaluate_into(self, loop: LoopState, outcome: TrainOutcome, progress, elapsed) -> None:
        """Evaluate; keep the state as the last good one (and the best one) and add a row."""
        assert self.optimizer is not None
        metrics = self.evaluate()
        val_loss = metrics["val"]["loss"]
        if not math.isfinite(metrics["train"]["loss"]):
            return
        loop.good_state = (
            copy.deepcopy(self.modules.state_dict()),
            copy.deepcopy(self.optimizer.state_dict()),
        )
        if val_loss < loop.best_loss or not math.isfinite(loop.best_loss):
            loop.best_loss = val_loss
            loop.best_state = loop.good_state[0]
            outcome.best_epoch = loop.epoch
        row = HistoryRow(
            epoch=loop.epoch,
            step=loop.step,
            time_s=elapsed(),
            lr=self.settings.lr * loop.factor,
            train_loss=metrics["train"]["loss"],
            val_loss=val_loss,
            train_mse=metrics["train"]["mse"],
            val_mse=metrics["val"]["mse"],
            val_pos_rmse_mm=metrics["val"]["pos_rmse_mm"],
            val_rot_rmse_deg=metrics["val"]["rot_rmse_deg"],
        )
        outcome.history.append(row)
        if progress is not None:
            progress(row)

    def _state(self, loop: LoopState, outcome: TrainOutcome, elapsed: float) -> dict:
        """The loop's state at an epoch boundary (references, not copies)."""
        assert self.optimizer is not None
        return loop.as_dict(outcome, self.optimizer.state_dict(), elapsed)

    def _restore(self, state: dict) -> tuple[LoopState, TrainOutcome]:
        """The loop and outcome of :meth:`_state`; the optimizer is loaded from it."""
        if self.optimizer is not None:
            self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
        return LoopState.from_dict(state)


class _Stop(Exception):
    """Internal: leave the training loop."""
