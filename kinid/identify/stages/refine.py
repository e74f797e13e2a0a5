"""The ``refine`` stage: Levenberg-Marquardt on geometry and angles, and its report section."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.identify.learning.dataset import evenly_spaced
from kinid.identify.learning.training import encode_frames
from kinid.identify.refinement.refine import RefineOutcome, RefineSettings, refine
from kinid.identify.refinement.root_pose import FrameUnknowns, RootMarkers, refine_frames
from kinid.identify.stages.base import world_from_model
from kinid.identify.time_offsets import CONVERGED_S, MAX_PASSES, fold_step
from kinid.identify.uncertainty.standard_errors import joint_std

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = [
    "REJECT_OUTLIERS",
    "RefineStage",
    "frame_unknowns",
    "refine_settings",
    "refined_joint_std",
    "refinement_report",
]

REJECT_OUTLIERS = 10.0
"""Residual norm, in medians, above which the refinement leaves a (frame, body) pair out."""
GAUGE_ROUNDS = 2
"""Rounds of removing a calibration's change along its free directions (and polishing)."""
POLISH_ITERATIONS = 20
"""Most Levenberg-Marquardt iterations of each polish after such a removal."""


class RefineStage:
    """Levenberg-Marquardt on geometry and the training frames' angles.

    See :mod:`kinid.identify.refinement.refine`.

    At most :attr:`kinid.identify.config.IdentifyConfig.refine_frames` training frames (evenly
    spaced in time) take part; the standard errors of the reported joints are computed at the
    optimum. A root segment measured by markers has its pose refined with the angles
    (:mod:`kinid.identify.refinement.root_pose`). Skipped with ``refine=False`` or nothing to
    learn.
    """

    name = "refine"
    rerun_on_resume = False

    def run(self, run: IdentifyRun) -> None:
        """Set the run's ``refinement`` and ``joint_std`` (the geometry is refined in place)."""
        if not run.config.refine or not run.geometry:
            return
        dataset, chain = run.dataset, run.chain
        device = run.model.device
        frames = evenly_spaced(dataset.train_frames, run.config.refine_frames)
        batch = dataset.batch(frames, device)
        start, _ = encode_frames(run.encoder, chain, dataset, frames)
        settings = refine_settings(run)
        before = _start_values(run)
        unknowns = frame_unknowns(run)
        angles, run.refinement = refine_frames(unknowns, run.geometry, batch, start, settings)
        if chain.readings is not None:
            angles = _closest_to_start(run, batch, angles, before, settings)
        if chain.readings is not None and chain.readings.streams:
            angles, batch = _fold_time_offsets(run, frames, angles, settings)
        run.refinement.frames = frames
        with torch.no_grad():  # the measured columns: their readings at the refined offsets
            run.refinement.angles = chain.joint_values(angles, batch.readings)
        run.joint_std = refined_joint_std(run, run.refinement)


def frame_unknowns(run: IdentifyRun) -> FrameUnknowns:
    """What the refinement solves per frame of ``run`` (its root's pose too, for marker roots)."""
    return FrameUnknowns(run.chain, RootMarkers.of(run.recording, run.chain.anchor_name))


def _flat(params: list[torch.nn.Parameter]) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in params]).clone()


def _start_values(run: IdentifyRun) -> torch.Tensor:
    """The geometry to stay closest to: the start model's joints and offsets, else as now.

    The joints' parameters and the readings' offsets are the start model's (the file's, zero
    offsets: :attr:`IdentifyRun.start_state`), whatever the autoencoder did with them; the
    trackers and the registration, which no file gives, are the values the refinement starts
    from (the calibration start's).
    """
    lookup = {id(p): name for name, p in run.chain.named_parameters()}
    saved = run.start_state or {}
    values = []
    for param in run.geometry:
        name = lookup[id(param)]
        own = name.startswith(("model.joint_modules.", "readings.")) and name in saved
        values.append((saved[name] if own else param).detach().reshape(-1).to(param))
    return torch.cat(values).clone()


def _closest_to_start(run: IdentifyRun, batch, angles, before, settings) -> torch.Tensor:
    """Move a calibration along its free directions to the fit closest to the start model.

    With joint readings the fit leaves directions free that no measurement sees (an offset
    traded with the lines below it, the registration with the lines, ...). Of all the models
    that fit equally, the report and the export give the one whose parameters differ least
    from :func:`_start_values` (the robot's file): the change's part along the free directions
    is taken out, and the refinement polishes the fit from there (its steps, damped and least-norm,
    hardly move along those directions again), :data:`GAUGE_ROUNDS` times. The covariance of
    the last refinement (a pseudo-inverse) is that gauge's.
    """
    sizes = [p.numel() for p in run.geometry]
    polish = replace(settings, max_iterations=POLISH_ITERATIONS)
    first = run.refinement
    for _ in range(GAUGE_ROUNDS):
        free = run.refinement.null_space
        if free is None or free.shape[1] == 0:
            break
        change = _flat(run.geometry) - before
        moved = _flat(run.geometry) - free @ (free.T @ change)
        with torch.no_grad():
            for param, value in zip(run.geometry, moved.split(sizes), strict=True):
                param.copy_(value.reshape(param.shape))
        angles, outcome = refine(run.chain, run.geometry, batch, angles, polish)
        run.refinement = first = _continued(first, outcome)
    return angles


def _fold_time_offsets(run: IdentifyRun, frames, angles, settings):
    """Sample the readings again at the estimated time offsets and polish, until they settle.

    The refinement estimates each stream's offset linearised about the offset the readings
    were sampled at (:mod:`kinid.identify.time_offsets`); each pass moves the estimate into the
    sampling and polishes the fit, at most :data:`kinid.identify.time_offsets.MAX_PASSES` times
    or until a step is below :data:`kinid.identify.time_offsets.CONVERGED_S`. The last step is
    folded in without a polish: it is below the offsets' resolution.
    """
    polish = replace(settings, max_iterations=POLISH_ITERATIONS)
    first = run.refinement
    for _ in range(MAX_PASSES):
        if fold_step(run) < CONVERGED_S:
            break
        batch = run.dataset.batch(frames, run.model.device)
        angles, outcome = refine(run.chain, run.geometry, batch, angles, polish)
        run.refinement = first = _continued(first, outcome)
    else:
        fold_step(run)
    return angles, run.dataset.batch(frames, run.model.device)


def _continued(first: RefineOutcome, outcome: RefineOutcome) -> RefineOutcome:
    """``outcome`` of a polish, counted from the refinement ``first`` it continues."""
    outcome.iterations += first.iterations
    outcome.rescued_frames += first.rescued_frames
    outcome.cost_start = first.cost_start
    outcome.history = first.history + outcome.history
    return outcome


def refined_joint_std(run: IdentifyRun, outcome: RefineOutcome) -> dict:
    """The joints' standard errors from a refinement's covariance, at the chain's geometry."""
    chain = run.chain
    reference = None
    if chain.readings is not None:
        zeros = torch.zeros(run.model.n_dof, dtype=torch.float64)

        def reference() -> torch.Tensor:
            return chain.readings.raw_zero(zeros.to(run.model.dtype)).detach().double()

    return joint_std(
        run.model,
        run.geometry,
        outcome.covariance,
        chain.measured_frames(),
        lambda: world_from_model(chain),
        null_space=outcome.null_space,
        reference=reference,
    )


def refine_settings(run: IdentifyRun) -> RefineSettings:
    """The refinement's settings from the run's configuration (robust weights, scales)."""
    train = run.config.train
    return RefineSettings(
        huber=RefineSettings.huber if run.config.robust else 0.0,
        reject=REJECT_OUTLIERS if run.config.robust else 0.0,
        pos_scale=train.pos_scale,
        rot_scale=train.rot_scale,
        max_iterations=run.config.refine_iterations,
        per_body=run.chain.readings is not None,
        progress=run.refine_progress,
    )


def refinement_report(run: IdentifyRun) -> dict | None:
    """``report.json``'s ``refinement``: what the Levenberg-Marquardt stage did, or None."""
    outcome = run.refinement
    if outcome is None:
        return None
    out = {
        "iterations": outcome.iterations,
        "converged": outcome.converged,
        "cost_start": outcome.cost_start,
        "cost_end": outcome.cost_end,
        "frames": int(len(outcome.frames)),
        "downweighted_pairs": outcome.downweighted,
        "rescued_frames": outcome.rescued_frames,
    }
    if outcome.weights is not None:
        weights = outcome.weights.detach().cpu().numpy()
        measured = run.dataset.mask[torch.as_tensor(outcome.frames)].cpu().numpy()
        if run.dataset.anchor is not None:
            measured[:, run.dataset.anchor] = False
        low = (weights <= 0.0) & measured
        bodies = run.dataset.bodies
        out["outlier_frames"] = {
            "rule": f"left out: residual norm over {REJECT_OUTLIERS:g}x the median of "
            + ("the body's pairs" if run.chain.readings is not None else "all (frame, body) pairs"),
            "count": int(low.any(axis=1).sum()),
            "per_body": {bodies[b]: int(low[:, b].sum()) for b in range(len(bodies))},
            "frames": [int(f) for f in np.asarray(outcome.frames)[low.any(axis=1)][:200]],
        }
    if outcome.root is not None:
        out["root_pose"] = _root_pose(run, outcome.root)
    return out


def _root_pose(run: IdentifyRun, root: torch.Tensor) -> dict:
    """``root_pose``: how far the refinement moved the root from its markers' rigid fit (RMS).

    The rotation and the translation of the correction, at the markers' centroid.
    """
    root = root.detach().double().cpu()
    angles = 2.0 * torch.atan(0.5 * root[:, :3].norm(dim=1))  # the rotation of (1, ω/2)
    return {
        "segment": run.chain.anchor_name,
        "rule": "the root's pose in each refined frame: its markers' rigid fit, corrected with "
        "the angles (its markers are residuals)",
        "rotation_rms_deg": float(np.degrees(angles.square().mean().sqrt())),
        "translation_rms_mm": 1e3 * float(root[:, 3:].square().sum(1).mean().sqrt()),
    }
