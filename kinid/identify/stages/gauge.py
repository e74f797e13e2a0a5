"""The ``gauge`` stage: the canonical gauge, the encoder following it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from kinid.identify.gauges.calibration import fold_readings
from kinid.identify.gauges.canonical import canonicalize
from kinid.identify.learning.encoder_fit import REFIT_STEPS, fit_encoder_to_angles
from kinid.identify.learning.train_state import capped_epochs
from kinid.identify.learning.training import coordinate_scales
from kinid.identify.stages.base import fit_encoder

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["GaugeStage"]


class GaugeStage:
    """Canonical gauges (:mod:`kinid.identify.gauges.canonical`).

    The encoder follows the change of coordinates. After a refinement it is refitted to the
    refined frames' coordinates (:func:`kinid.identify.learning.encoder_fit.fit_encoder_to_angles`,
    ``refit_epochs``, at most :data:`kinid.identify.learning.encoder_fit.REFIT_STEPS` Adam steps);
    without one, it is refitted on the reconstruction loss only when it cannot follow the change
    exactly.
    """

    name = "gauge"
    rerun_on_resume = False

    def run(self, run: IdentifyRun) -> None:
        """Set the run's ``gauge`` and ``refit`` (the model and the encoder change in place)."""
        fix = canonicalize(run.model, run.initial, run.chain)
        fix.readings = fold_readings(run.model, run.initial, run.chain)
        for column, entry in zip(
            getattr(run.chain.readings, "columns", []), fix.readings.values(), strict=True
        ):
            if entry["folded"]:  # the model's coordinate is now the reading (times its scale)
                if "offset_deg" in entry:
                    fix.offset[column] -= math.radians(entry["offset_deg"])
                else:
                    fix.offset[column] -= 1e-3 * entry["offset_mm"]
        run.gauge = fix
        exact = True
        device = run.model.device
        if fix.changes_angles:
            dtype = run.model.dtype
            scale = torch.as_tensor(fix.scale, dtype=dtype, device=device)
            offset = torch.as_tensor(fix.offset, dtype=dtype, device=device)
            exact = run.encoder.reparametrize(scale, offset)
        if run.refinement is None and exact:
            return
        batch = run.dataset.batch(run.dataset.train_frames, device)
        if run.encoder.warm_start(run.chain, batch):
            return
        refined = run.refinement
        if refined is not None and refined.angles is not None and run.config.refit_epochs:
            # the refined frames' coordinates, in the canonical gauge
            scale = torch.as_tensor(fix.scale).to(refined.angles)
            offset = torch.as_tensor(fix.offset).to(refined.angles)
            targets = refined.angles * scale + offset
            train = run.config.train
            run.refit = fit_encoder_to_angles(
                run.encoder,
                run.dataset,
                refined.frames,
                targets.to(device),
                coordinate_scales(run.model, train.pos_scale, train.rot_scale).to(device),
                capped_epochs(
                    run.config.refit_epochs, len(refined.frames), train.batch_size, REFIT_STEPS
                ),
                run.generator,
                batch_size=train.batch_size,
                lr=train.lr,
            )
        elif run.config.warmup_epochs:
            fit_encoder(run, "encoder refit", final_lr_fraction=0.1)
