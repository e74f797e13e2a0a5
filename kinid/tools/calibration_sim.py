"""Synthetic robot calibrations with a known truth (tests and the calibration benchmark).

A robot is posed at configurations sampled in joint space; its controller reports raw readings
``r = q - o`` (the true joint offsets ``o``), and an external instrument measures its tool:

- ``measure="pose"``: a motion-capture rigid body on the flange, at an unknown offset from the
  flange frame, measured with ``noise_mm`` (per axis) and ``noise_deg`` (per axis);
- ``measure="point"``: a laser tracker's reflector at an unknown point on the flange, measured
  with ``noise_mm`` per axis.

The instrument's frame is an unknown rigid placement of the robot's base (a rotation up to 180°,
a translation of 1-2 m). ``base_tracked`` adds a cluster on the (static) base.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch

from kinid.errors import ConfigError
from kinid.geometry import np_matrix_to_quat, np_rotvec_to_matrix
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.model.kinematic_model import KinematicModel
from kinid.recording.recording import Recording
from kinid.tools.simulate import random_rotation

__all__ = ["MAX_SAMPLE_ANGLE", "simulate_calibration", "joint_space_samples", "unknowns"]

MAX_SAMPLE_ANGLE = math.pi
"""Half-width of the sampled range of a joint without (or with wider) limits."""


def joint_space_samples(model: KinematicModel, count: int, rng: np.random.Generator) -> np.ndarray:
    """``(count, n_dof)`` configurations uniform in the middle 90 % of each joint's range."""
    ranges = model.joint_ranges().numpy().copy()
    centre = model.qpos0().numpy()
    low = np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], centre - MAX_SAMPLE_ANGLE)
    high = np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], centre + MAX_SAMPLE_ANGLE)
    low, high = (
        np.maximum(low, centre - MAX_SAMPLE_ANGLE),
        np.minimum(high, centre + MAX_SAMPLE_ANGLE),
    )
    middle, half = 0.5 * (low + high), 0.45 * (high - low)
    return middle + half * rng.uniform(-1.0, 1.0, size=(count, model.n_dof))


def unknowns(
    truth: KinematicModel, measure: str, offsets_deg: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What a calibration does not know: the readings' offsets, the registration, the tracker.

    Returns:
        ``(offsets, registration, tracker)``: ``(n_dof,)`` offsets uniform in ``±offsets_deg``
        (slides: the same number in mm); the ``(4, 4)`` instrument ← model world (any rotation,
        1-2 m away); the ``(4, 4)`` tracker in the flange (a pose's up to 25°, 2-5 cm).
    """
    offsets = rng.uniform(-1.0, 1.0, size=truth.n_dof)
    for name, joint in truth.joints().items():
        scale = math.radians(offsets_deg) if joint.angular else 1e-3 * offsets_deg
        offsets[list(truth.joint_columns(name))] *= scale
    registration = random_rotation(rng, 180.0)
    registration[:3, 3] = rng.uniform(-1.0, 1.0, size=3) + np.array([0.0, 0.0, 1.0])
    tracker = random_rotation(rng, 25.0 if measure == "pose" else 0.0)
    direction = rng.normal(size=3)
    tracker[:3, 3] = rng.uniform(0.02, 0.05) * direction / np.linalg.norm(direction)
    return offsets, registration, tracker


def simulate_calibration(
    truth: KinematicModel,
    flange: str,
    poses: int = 500,
    *,
    offsets_deg: float = 1.0,
    measure: str = "pose",
    noise_mm: float = 0.5,
    noise_deg: float = 0.2,
    base_tracked: bool = False,
    seed: int = 0,
) -> tuple[Recording, dict]:
    """A calibration recording of the robot ``truth`` and what is true about it.

    Args:
        truth: The true robot (its geometry is what a calibration should find).
        flange: The measured link (the tool flange).
        poses: Configurations, sampled by :func:`joint_space_samples`.
        offsets_deg: The readings' true offsets are uniform in ``±offsets_deg`` (slides: the
            same number in mm).
        measure: ``pose`` or ``point`` (see the module docstring).
        noise_mm: Position noise per axis (mm).
        noise_deg: Rotation noise per axis (deg), for ``measure="pose"``.
        base_tracked: Also measure a cluster on the (static) base link, as a pose.
        seed: Random seed.

    Returns:
        ``(recording, truth)``: the recording (the flange, the base when tracked, and a joint
        reading per coordinate) and ``{"offsets": (n_dof,) rad, "q": (m, n_dof),
        "registration": (4, 4) instrument ← model world, "tracker": (4, 4) in the flange,
        "joints": the joint geometry at the raw zero in the measured frames}``.

    Raises:
        ConfigError: An unknown ``measure`` or fewer than one pose.
    """
    if measure not in ("pose", "point") or poses < 1:
        raise ConfigError("simulate_calibration: measure must be pose or point, poses >= 1")
    rng = np.random.default_rng(seed)
    q = joint_space_samples(truth, poses, rng)
    offsets, registration, tracker = unknowns(truth, measure, offsets_deg, rng)
    base = truth.frame_names[0]
    with torch.no_grad():
        world = truth(torch.tensor(q), frames=[flange, base])
    flange_poses = registration @ world[flange].double().numpy() @ tracker
    noisy = flange_poses.copy()
    noisy[:, :3, 3] += rng.normal(0.0, 1e-3 * noise_mm, size=(poses, 3))
    measured: dict[str, np.ndarray] = {}
    points: dict[str, np.ndarray] = {}
    if measure == "pose":
        turn = np_rotvec_to_matrix(rng.normal(0.0, math.radians(noise_deg), size=(poses, 3)))
        noisy[:, :3, :3] = flange_poses[:, :3, :3] @ turn
        measured[flange] = noisy
    else:
        points[flange] = noisy[:, :3, 3]
    base_tracker = random_rotation(rng, 25.0)
    if base_tracked:
        base_pose = registration @ world[base].double().numpy() @ base_tracker
        base_noisy = base_pose.copy()
        base_noisy[:, :3, 3] += rng.normal(0.0, 1e-3 * noise_mm, size=(poses, 3))
        turn = np_rotvec_to_matrix(rng.normal(0.0, math.radians(noise_deg), size=(poses, 3)))
        base_noisy[:, :3, :3] = base_pose[:, :3, :3] @ turn
        measured = {base: base_noisy, **measured}
    readings = {name: q[:, k] - offsets[k] for k, name in enumerate(truth.joint_names)}
    recording = Recording.from_arrays(
        measured,
        np.arange(poses, dtype=np.float64),
        points=points,
        joints=readings,
        meta={"simulated": True},
    )
    framed = copy.deepcopy(truth)
    tracked = {
        flange: framed.add_tracker(
            flange, pos=tracker[:3, 3], quat=np_matrix_to_quat(tracker[:3, :3])
        )
    }
    if base_tracked:
        tracked[base] = framed.add_tracker(
            base, pos=base_tracker[:3, 3], quat=np_matrix_to_quat(base_tracker[:3, :3])
        )
    zero = torch.tensor(offsets)  # the raw zero: every reading at 0
    return recording, {
        "offsets": offsets,
        "q": q,
        "registration": registration,
        "tracker": tracker,
        "joints": joint_geometry(framed, tracked, registration, zero),
    }
