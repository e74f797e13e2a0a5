"""The ``gauge`` stage: the canonical gauge, the encoder following it."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from kinid.identify.gauge import canonicalize
from kinid.identify.stages.base import fit_encoder

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["GaugeStage"]


class GaugeStage:
    """Canonical gauges (:mod:`kinid.identify.gauge`).

    The encoder follows the change of coordinates, and is refitted after a refinement (or when it
    cannot follow exactly).
    """

    name = "gauge"
    rerun_on_resume = False

    def run(self, run: IdentifyRun) -> None:
        """Set the run's ``gauge`` (the model and the encoder are changed in place)."""
        fix = canonicalize(run.model, run.initial, run.chain)
        run.gauge = fix
        exact = True
        device = run.model.frame_transforms[0].pos.device
        if fix.changes_angles:
            dtype = run.model.frame_transforms[0].pos.dtype
            scale = torch.as_tensor(fix.scale, dtype=dtype, device=device)
            offset = torch.as_tensor(fix.offset, dtype=dtype, device=device)
            exact = run.encoder.reparametrize(scale, offset)
        if run.refinement is None and exact:
            return
        batch = run.dataset.batch(run.dataset.train_frames, device)
        if not run.encoder.warm_start(run.chain, batch) and run.config.warmup_epochs:
            fit_encoder(run, "encoder refit", final_lr_fraction=0.1)
