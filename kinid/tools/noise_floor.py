"""The noise floor of a simulated recording: the refinement started at the truth.

What the estimator finds when nothing but the noise is in its way: the true model with the true
tracker offsets and the true per-frame angles, refined on the same training frames that
``kinid identify`` uses. An identification at its floor has found the optimum the data admit;
the accuracy benchmark and the tests compare runs against it recording by recording.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from kinid.geometry import np_matrix_to_quat
from kinid.identify.chain import REGISTRATION, TrackedChain
from kinid.identify.config import IdentifyConfig
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.refinement.refine import RefineOutcome, RefineSettings, refine
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.identify.uncertainty.standard_errors import joint_std
from kinid.model.kinematic_model import BODY_TRANSFORMS, KinematicModel
from kinid.recording.recording import Recording

__all__ = ["NoiseFloor", "noise_floor"]


@dataclass
class NoiseFloor:
    """The refinement from the truth.

    Attributes:
        joints: The refined joints in ``report.json``'s format (what
            :func:`kinid.tools.evaluate.compare_joints` takes), each with its ``std``.
        outcome: The refinement's outcome.
    """

    joints: dict
    outcome: RefineOutcome


def noise_floor(
    model: KinematicModel,
    recording: Recording,
    truth: dict,
    q: np.ndarray,
    config: IdentifyConfig | None = None,
) -> NoiseFloor:
    """Refine ``model`` (the truth, in place) on ``recording`` from the true offsets and angles.

    Args:
        model: The true model (``kinid simulate``'s input); its parameters are refined in place.
        recording: The simulated recording.
        truth: :func:`kinid.tools.simulate.simulate`'s truth (its tracker offsets are used).
        q: ``(frames, n_dof)`` true coordinates of every frame of the recording.
        config: The identification settings whose validation split and residual scales are
            used (the defaults when None).

    Returns:
        The refined joints with their standard errors, and the refinement's outcome.
    """
    config = config or IdentifyConfig()
    chain = TrackedChain(model, recording.bodies)
    offsets = truth["simulation"]["tracker_offsets"]
    index = {name: i for i, name in enumerate(model.frame_names)}
    with torch.no_grad():
        for body, tracker in zip(chain.bodies, chain.trackers, strict=True):
            offset = np.asarray(offsets[body], dtype=np.float64)
            transform = model.frame_transforms[index[tracker]]
            transform.quat_raw.copy_(torch.as_tensor(np_matrix_to_quat(offset[:3, :3])))
            transform.pos.copy_(torch.as_tensor(offset[:3, 3]))
    dataset = PoseDataset(recording, chain, config.val_fraction)
    groups = [g for g in model.parameter_groups() if g != BODY_TRANSFORMS]
    params = chain.geometry_parameters((*groups, REGISTRATION))
    batch = dataset.batch(dataset.train_frames)
    q_true = torch.as_tensor(q[dataset.train_frames], dtype=torch.float64)
    settings = RefineSettings(pos_scale=config.train.pos_scale, rot_scale=config.train.rot_scale)
    _, outcome = refine(chain, params, batch, q_true, settings)
    tracked = dict(zip(chain.bodies, chain.trackers, strict=True))
    joints = joint_geometry(model, tracked)
    if outcome.covariance is not None:
        for name, std in joint_std(model, params, outcome.covariance, tracked).items():
            joints[name]["std"] = std
    return NoiseFloor(joints, outcome)
