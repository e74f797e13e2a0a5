"""The ``report`` stage: angles of every frame and ``report.json``, one function per section."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.identify.learning.training import encode_frames
from kinid.identify.run_metrics import ik_metrics, run_metrics
from kinid.identify.stages.base import world_from_model
from kinid.identify.stages.refine import refinement_report
from kinid.identify.time_offsets import time_offsets_report
from kinid.identify.uncertainty.diagnostics import diagnose, identifiability
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.identify.uncertainty.readings_report import readings_report
from kinid.version import versions

if TYPE_CHECKING:
    from kinid.identify.learning.encoder import Encoder
    from kinid.identify.run import IdentifyRun
    from kinid.model.kinematic_model import KinematicModel

__all__ = ["METRIC_DEFINITIONS", "TRAINING_LOSS", "ReportStage"]

TRAINING_LOSS = (
    "mean over measured (frame, body) pairs of |Δp|²/pos_scale² + ‖ΔR‖²_F/(2·rot_scale²)"
)
"""What the ``ae`` and ``ica`` reconstruction loss is, as written in report.json."""
VARIATIONAL_LOSS = "Gaussian NLL of the scaled residual (learnable std) + weight·KL"
"""What a variational regularizer's loss is, as written in report.json."""
METRIC_DEFINITIONS = {
    "mse": "mean squared error over all 16 entries of the 4x4 pose matrices of every "
    "measured (frame, tracked body) pair, metres (the reference paper's Table I)",
    "pos_rmse_mm": "RMS position error of the tracked bodies (anchor excluded), mm",
    "val_ik_*": "the same on the validation frames with each frame's angles solved by "
    "inverse kinematics instead of encoded: the identified model's own fit",
    "rot_rmse_deg": "RMS rotation angle error of the tracked bodies (anchor excluded), degrees",
}
"""``report.json``'s ``metric_definitions``."""


class ReportStage:
    """Angles of every frame, metrics and the joint geometry in the measured frames."""

    name = "report"
    rerun_on_resume = False

    def run(self, run: IdentifyRun) -> None:
        """Set the run's ``angles`` and ``report``."""
        run.angles = _angles(run)
        metrics = run_metrics(run)
        registration = world_from_model(run.chain)
        tracked = dict(zip(run.chain.bodies, run.chain.trackers, strict=True))
        run.report = {
            "joints": _joints(run, run.chain.measured_frames(), registration),
            "metrics": {**metrics["summary"], **ik_metrics(run), "per_body": metrics["per_body"]},
            "start_metrics": run.start_metrics.get("summary", {}),
            "initial_guess": run.initial_guess,
            "refinement": refinement_report(run),
            "exploration": run.exploration,
            "joint_readings": readings_report(run),
            "time_offsets": time_offsets_report(run),
            "gauge": None if run.gauge is None else run.gauge.as_dict(),
            "training_loss": VARIATIONAL_LOSS if run.regularizer.variational else TRAINING_LOSS,
            "loss_scales": {
                "pos_scale_m": run.config.train.pos_scale,
                "rot_scale_rad": run.config.train.rot_scale,
            },
            "metric_definitions": dict(METRIC_DEFINITIONS),
            "data": _data(run),
            "model": _model(run.model),
            "tracker_offsets": _tracker_offsets(run.model, tracked),
            "registration": None if registration is None else registration.tolist(),
            "training": _training(run),
            "regularizer": {"name": run.config.reg, "weight": run.regularizer.weight},
            "encoder": {"name": run.config.encoder, "options": _encoder_options(run.encoder)},
            "config": run.config.as_dict(),
            "versions": versions(),
            "timing": {},
        }


def _angles(run: IdentifyRun) -> np.ndarray:
    """``(m, n_dof)`` encoded angles of every frame, NaN where a frame is not usable."""
    dataset = run.dataset
    usable = np.flatnonzero(dataset.usable)
    q, _ = encode_frames(run.encoder, run.chain, dataset, usable)
    angles = np.full((run.recording.n_frames, run.model.n_dof), np.nan)
    angles[usable] = q.cpu().double().numpy()
    return angles


def _joints(run: IdentifyRun, tracked: dict[str, str], registration: np.ndarray | None) -> dict:
    """``joints``: geometry in the measured frames, diagnostics, standard errors, verdicts."""
    reference = None
    if run.chain.readings is not None:  # the raw zero: a reading's offset not folded
        zeros = torch.zeros(run.model.n_dof, dtype=run.model.dtype)
        reference = run.chain.readings.raw_zero(zeros).detach().double()
    joints = joint_geometry(run.model, tracked, registration, reference)
    diagnose(run.model, run.angles, joints)
    ambiguous = (run.exploration or {}).get("ambiguous_joints", {})
    for name, std in (run.joint_std or {}).items():
        if name in joints:
            joints[name]["std"] = std
            verdict = identifiability(std, joints[name], ambiguous.get(name))
            joints[name]["identifiability"] = verdict
    return joints


def _data(run: IdentifyRun) -> dict:
    """``data``: the recording and its split, and what of it was left out.

    ``readings_left_out``: joint readings that are not coordinates of the model, each with why
    (:func:`kinid.identify.chain.read_coordinates`); ``tf_frames_left_out``: a ROS bag's tf
    frames posed outside the instrument's frame, each with its parent (the bag reader's).
    """
    rec, dataset = run.recording, run.dataset
    left_out, frames = run.chain.readings_left_out, rec.meta.get("tf_frames_left_out")
    return {
        "source": rec.source,
        "source_abs": str(Path(rec.source).resolve()) if rec.source else None,
        "frames": rec.n_frames,
        "bodies": rec.bodies,
        "rate_hz": rec.rate(),
        "missing_fraction": rec.missing_fraction(),
        "anchor": run.chain.anchor_name,
        "train_frames": int(len(dataset.train_frames)),
        "val_frames": int(len(dataset.val_frames)),
        "unusable_frames": int((~dataset.usable).sum()),
        **({"alignment": rec.meta["alignment"]} if "alignment" in rec.meta else {}),
        **({"readings_left_out": dict(left_out)} if left_out else {}),
        **({"tf_frames_left_out": frames} if frames else {}),
    }


def _model(model: KinematicModel) -> dict:
    """``model``: what was identified (a xacro's file, arguments and packages under ``xacro``)."""
    from kinid.model.formats.xacro_reader import xacro_record

    section = {
        "name": model.name,
        "source": model.source,
        "source_abs": str(Path(model.source).resolve()) if model.source else None,
        "dof": model.n_dof,
        "joint_names": list(model.joint_names),
    }
    record = xacro_record(model)
    if record is not None:
        section["xacro"] = record
    return section


def _tracker_offsets(model: KinematicModel, tracked: dict[str, str]) -> dict:
    """``tracker_offsets``: each tracker's pose in its body (``pos``, ``quat``)."""
    offsets = {}
    for body, tracker in tracked.items():
        transform = model.frame_transforms[model.frame_names.index(tracker)]
        pos, quat = transform.numpy()
        offsets[body] = {"pos": pos.tolist(), "quat": quat.tolist()}
    return offsets


def _training(run: IdentifyRun) -> dict:
    """``training``: what the autoencoder stage and the warm-up did."""
    outcome, warmup = run.outcome, run.warmup
    return {
        "epochs": len(outcome.history) and outcome.history[-1].epoch,
        "best_epoch": outcome.best_epoch,
        "stop_reason": outcome.stop_reason,
        "nonfinite_backoffs": outcome.backoffs,
        "warmup_epochs": len(warmup.history) and warmup.history[-1].epoch,
        "refit": None if run.refit is None else run.refit.as_dict(),
    }


def _encoder_options(encoder: Encoder) -> dict:
    """``encoder.options``: the encoder's parsed options, JSON-ready."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in encoder.options.items()}
