"""The ``prepare`` stage: the model bound to the data, the plugins built."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.errors import ConfigError, DataError, KinidError, UnknownNameError
from kinid.geometry import np_nearest_rotation
from kinid.identify.chain import REGISTRATION, TrackedChain, find_anchor, read_coordinates
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.learning.encoder import EncoderContext
from kinid.identify.markers import bind_markers
from kinid.identify.model_view import ModelView
from kinid.identify.readings import JOINT_OFFSETS, JOINT_SCALES, TIME_OFFSETS
from kinid.identify.time_offsets import time_streams
from kinid.model.kinematic_model import BODY_TRANSFORMS
from kinid.plugins.manager import encoders, regularizers

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["UNIT_MISMATCH_RATIO", "STATIC_MM", "STATIC_DEG", "PrepareStage"]

UNIT_MISMATCH_RATIO = 100.0
"""Data-to-model size ratio beyond which the recording's length unit is taken to be wrong."""
STATIC_MM = 2.0
STATIC_DEG = 0.5
"""With joint readings, a tracked root whose position and rotation stay within these of their
means (RMS) is a static base: a body of a registered chain, not the anchor
(:class:`kinid.identify.chain.TrackedChain` ``static_root``)."""


def _static_root(model, recording) -> bool:
    """Whether the recording has joint readings and its tracked root segment does not move."""
    if not recording.joints or model.floating_bodies():
        return False
    root = find_anchor(model, recording.bodies, list(recording.points))
    if root is None:
        return False
    poses = recording.poses[recording.bodies[root]]
    poses = poses[~np.isnan(poses[:, 0, 0])]
    spread_mm = 1e3 * np.sqrt(((poses[:, :3, 3] - poses[:, :3, 3].mean(0)) ** 2).sum(1).mean())
    mean_rotation = np_nearest_rotation(poses[:, :3, :3].mean(0))
    cos = (np.einsum("mij,ij->m", poses[:, :3, :3], mean_rotation) - 1.0) / 2.0
    spread_deg = np.degrees(np.sqrt(np.mean(np.arccos(np.clip(cos, -1.0, 1.0)) ** 2)))
    return bool(spread_mm < STATIC_MM and spread_deg < STATIC_DEG)


class PrepareStage:
    """Bind the model to the data and build the plugins.

    Trackers on the recorded bodies, the train/validation split, the encoder and the regularizer
    from their plugins, the geometry to learn. It is deterministic, and a resumed run runs it
    again to rebuild the run's structure before loading the checkpoint.
    """

    name = "prepare"
    rerun_on_resume = True

    def run(self, run: IdentifyRun) -> None:
        """Set the run's chain, dataset, generator, geometry, encoder and regularizer."""
        config = run.config
        reg_cls = regularizers().get(config.reg, context="--reg")
        enc_cls = encoders().get(config.encoder, context="--encoder")
        if reg_cls.variational and not enc_cls.supports_variational:
            raise ConfigError(
                f"--reg {config.reg} needs a variational encoder; --encoder {config.encoder} "
                "cannot output a variance"
            )
        torch.manual_seed(config.seed)
        run.generator = torch.Generator().manual_seed(config.seed)
        device = torch.device(config.device)
        if run.model.n_dof == 0:
            raise ConfigError(
                f"model {run.model.source or run.model.name} has no joint coordinates (q columns) "
                "to identify: every joint is fixed, floating or a mimic"
            )
        run.recording = bind_markers(run.model, _frame_names(run.model, run.recording))
        if not (run.recording.poses or run.recording.joints or run.recording.meta.get("markers")):
            raise DataError(
                "every body is measured by position only ("
                + ", ".join(run.recording.points)
                + ") and there are no joint readings: positions alone determine neither the "
                "joint angles nor the geometry; add the robot's joint readings "
                "(joint:<coordinate>) or a pose-tracked body",
                path=run.recording.source,
            )
        run.chain = TrackedChain(
            run.model,
            run.recording.bodies,
            points=list(run.recording.points),
            readings=list(run.recording.joints),
            learn_scale=config.reading_scale,
            static_root=_static_root(run.model, run.recording),
            time_streams=time_streams(
                run.recording,
                config.time_offset,
                read_coordinates(run.model, list(run.recording.joints))[0],
            ),
        )
        run.dataset = PoseDataset(run.recording, run.chain, config.val_fraction)
        check_units(run)
        run.chain.to(device)
        learn = config.learn
        if learn is None:
            groups = [g for g in run.model.parameter_groups() if g != BODY_TRANSFORMS]
            learn = (*groups, REGISTRATION, JOINT_OFFSETS, JOINT_SCALES, TIME_OFFSETS)
        run.geometry = run.chain.geometry_parameters(learn)
        view = ModelView.of_chain(run.chain)
        context = EncoderContext(
            joint_names=list(run.model.joint_names),
            q_center=run.model.qpos0(),
            q_range=run.model.joint_ranges(),
            n_bodies=run.dataset.n_bodies,
            anchored=run.chain.anchor is not None,
            n_train=len(run.dataset.train_frames),
            train=run.dataset.batch(run.dataset.train_frames),
            variational=reg_cls.variational,
            tracked_parents=run.chain.tracked_parents(),
            dof_bodies=run.chain.dof_bodies(),
            refined=config.refine and bool(run.geometry),
            model=view,
        )
        run.encoder = enc_cls(context, **config.encoder_options).to(device)
        run.regularizer = reg_cls(config.reg_weight, **config.reg_options).to(device)
        _bind(run.regularizer, view, config.reg)


def _bind(regularizer, view: ModelView, name: str) -> None:
    """Hand the regularizer the model; its refusal names it and the plugin that provides it."""
    try:
        regularizer.bind(view)
    except KinidError as error:
        origin = regularizers().origin(name)
        raise ConfigError(f"--reg {name} (plugin {origin!r}): {error}") from error


def check_units(run: IdentifyRun) -> None:
    """Refuse a recording whose bodies are ~1000× (or 1/1000×) farther apart than the model's.

    Compares the median distance of every tracked body from the first tracked body in the data
    with the same distances in the model at its file pose (tracker offsets of a few centimetres
    cannot explain a factor of 100).

    Raises:
        DataError: The sizes disagree by more than :data:`UNIT_MISMATCH_RATIO`, with the likely
            unit.
    """
    bodies = run.chain.bodies
    if len(bodies) < 2:
        return
    with torch.no_grad():
        model_poses = run.model(run.model.qpos0(), frames=bodies)
    data, model = [], []
    reference = run.recording.positions(bodies[0])
    for name in bodies[1:]:
        distance = np.linalg.norm(run.recording.positions(name) - reference, axis=1)
        distance = distance[np.isfinite(distance)]
        gap = model_poses[name][:3, 3] - model_poses[bodies[0]][:3, 3]
        if distance.size and float(gap.norm()) > 0.01:
            data.append(float(np.median(distance)))
            model.append(float(gap.norm()))
    if not data:
        return
    ratio = float(np.median(np.asarray(data) / np.asarray(model)))
    if ratio > UNIT_MISMATCH_RATIO or ratio < 1.0 / UNIT_MISMATCH_RATIO:
        guess = (
            "millimetres: pass --units mm"
            if ratio > 1.0
            else "kilometres, or the model is not in metres"
        )
        raise DataError(
            f"the tracked bodies are {ratio:.3g}× farther apart than in the model "
            f"({np.median(data):.4g} vs {np.median(model):.4g} in metres); the data look like "
            f"{guess}",
            path=run.recording.source,
        )


def _frame_names(model, recording):
    """The recording with kind-qualified body names (``body:torso``) renamed to model frames."""
    renames = {}
    for name in recording.bodies:
        try:
            frame = model.resolve_frame(name)
        except UnknownNameError:
            continue  # the chain names it, with the model's frames
        if frame != name:
            renames[name] = frame
    return recording.rename(renames) if renames else recording
