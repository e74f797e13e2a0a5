"""The ``initial guess`` stage: the starting geometry, the encoder fitted to it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from kinid.identify.run_metrics import run_metrics
from kinid.identify.stages.autoencoder import every_coordinate_read
from kinid.identify.stages.base import fit_encoder
from kinid.identify.start.calibration_start import calibration_start
from kinid.identify.start.functional_start import functional_start

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["InitialGuessStage"]


class InitialGuessStage:
    """The starting geometry, the encoder fitted to it, and the starting errors.

    The geometry is the model file's or the functional start
    (:func:`kinid.identify.start.functional_start.functional_start`), or, when joint readings give
    every coordinate, the calibration start
    (:func:`kinid.identify.start.calibration_start.calibration_start`); the encoder is fitted to it
    while the geometry is frozen (not when every coordinate is read).
    """

    name = "initial guess"
    rerun_on_resume = False

    def run(self, run: IdentifyRun) -> None:
        """Set the run's ``initial_guess``, ``warmup`` and ``start_metrics``."""
        config = run.config
        run.start_state = {k: v.detach().clone() for k, v in run.chain.state_dict().items()}
        run.initial_guess = calibration_start(run) or functional_start(run)
        device = run.model.device
        # the encoder starts at the angles the functional start gave its reference frames
        offset = torch.zeros(run.model.n_dof, dtype=torch.float64)
        for pair in run.initial_guess.get("pairs", {}).values():
            if "reference_angle_deg" in pair:
                column = run.model.joint_columns(pair["joint"])[pair.get("dof", 0)]
                offset[column] = math.radians(pair["reference_angle_deg"]) - float(
                    run.model.qpos0()[column]
                )
        if bool(offset.any()):
            dtype = run.model.dtype
            run.encoder.reparametrize(
                torch.ones_like(offset).to(device, dtype), offset.to(device, dtype)
            )
        train = run.dataset.batch(run.dataset.train_frames, device)
        if every_coordinate_read(run) and config.refine:
            pass  # nothing for the encoder to predict (the autoencoder stage is skipped too)
        elif not run.encoder.warm_start(run.chain, train) and config.warmup_epochs:
            run.warmup = fit_encoder(run, "warm-up", final_lr_fraction=1.0)
        run.start_metrics = run_metrics(run)
