"""The ``autoencoder`` stage: encoder and geometry trained together."""

from __future__ import annotations

from typing import TYPE_CHECKING

from kinid.identify.learning.training import Trainer, TrainOutcome
from kinid.identify.stages.base import forward_progress

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["AutoencoderStage", "every_coordinate_read"]


def every_coordinate_read(run: IdentifyRun) -> bool:
    """Whether the joint readings give every coordinate of every training frame."""
    readings = run.dataset.readings
    if readings is None:
        return False
    frames = run.dataset.train_frames
    return bool((~readings[frames].isnan()).all())


class AutoencoderStage:
    """Train encoder and geometry together (:class:`kinid.identify.learning.training.Trainer`).

    With a checkpoint the loop saves its state at epoch ends and a resumed run continues it at
    the saved epoch.
    """

    name = "autoencoder"
    rerun_on_resume = False

    def run(self, run: IdentifyRun) -> None:
        """Set the run's ``outcome`` (the encoder and the geometry are trained in place).

        Skipped when the refinement follows and every coordinate of every training frame is
        measured (joint readings): the encoder has nothing to predict, and the refinement
        solves the geometry directly from the calibration start.
        """
        if run.config.refine and every_coordinate_read(run):
            run.outcome = TrainOutcome(stop_reason="every coordinate measured")
            return
        trainer = Trainer(
            run.chain,
            run.encoder,
            run.regularizer,
            run.dataset,
            run.geometry,
            run.config.train,
            run.generator,
        )
        hook = resume = None
        if run.checkpoint is not None:
            hook = run.checkpoint.training_hook(run, self.name)
            resume = run.checkpoint.stage_state(self.name)
        run.outcome = trainer.run(
            forward_progress(run, "autoencoder"),
            checkpoint=hook,
            resume=resume,
            stop_on_interrupt=run.checkpoint is None,
        )
