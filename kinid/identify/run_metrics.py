"""The errors of a run's current state: through the encoder, and with angles solved by IK.

:func:`run_metrics` gives the training and validation errors overall and per body (the
``initial guess`` stage's ``start_metrics``, the report's ``metrics``); :func:`ik_metrics` the
validation errors of the identified model itself (``val_ik_*``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from kinid.identify.learning.dataset import evenly_spaced
from kinid.identify.learning.training import encode_frames
from kinid.identify.metrics import pose_errors, reported_errors
from kinid.identify.refinement.ik import solve_ik

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["IK_METRIC_FRAMES", "ik_metrics", "run_metrics"]

IK_METRIC_FRAMES = 5000
"""Most validation frames (evenly spaced) whose angles are solved by IK for the model's own fit."""

_KEYS = ("mse", "pos_rmse_mm", "rot_rmse_deg")


def run_metrics(run: IdentifyRun) -> dict:
    """Train/validation errors of the current state, overall and per body.

    Returns:
        ``{"summary": {"train_mse": ..., "val_pos_rmse_mm": ...}, "per_body": {body: {"train":
        {...}, "val": {...}}}}`` (a split without frames is left out).
    """
    dataset, chain = run.dataset, run.chain
    summary: dict = {}
    per_body: dict = {name: {} for name in dataset.bodies}
    for label, frames in (("train", dataset.train_frames), ("val", dataset.val_frames)):
        if len(frames) == 0:
            continue
        _, pred = encode_frames(run.encoder, chain, dataset, frames)
        batch = dataset.batch(frames, pred.device)
        errors = reported_errors(pred, batch.world, batch.mask, dataset.anchor, dataset.points)
        for key in _KEYS:
            summary[f"{label}_{key}"] = errors[key]
        for index, name in enumerate(dataset.bodies):
            only = torch.zeros_like(batch.mask)
            only[:, index] = batch.mask[:, index]
            body = pose_errors(pred, batch.world, only, dataset.points)
            per_body[name][label] = {k: body[k] for k in _KEYS}
    return {"summary": summary, "per_body": per_body}


def ik_metrics(run: IdentifyRun) -> dict:
    """Validation errors of the identified model itself: each frame's angles solved by IK.

    The ``val_*`` metrics go through the encoder (the reference's measure); these say how well
    the geometry explains the held-out frames when the angles are the best ones
    (``val_ik_mse``, ``val_ik_pos_rmse_mm``, ``val_ik_rot_rmse_deg``).
    """
    dataset, chain, train = run.dataset, run.chain, run.config.train
    frames = evenly_spaced(dataset.val_frames, IK_METRIC_FRAMES)
    if len(frames) == 0:
        return {}
    start, _ = encode_frames(run.encoder, chain, dataset, frames)
    batch = dataset.batch(frames, start.device)
    q = solve_ik(chain, batch, start, pos_scale=train.pos_scale, rot_scale=train.rot_scale)
    with torch.no_grad():
        pred = chain(q, batch.anchor, batch.readings)
    errors = reported_errors(pred, batch.world, batch.mask, dataset.anchor, dataset.points)
    return {f"val_ik_{key}": errors[key] for key in _KEYS}
