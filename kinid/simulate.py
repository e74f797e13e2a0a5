"""Synthetic recordings from a model's own geometry (known truth for tests and benchmarks).

Every DOF follows a smooth random motion inside its joint range: a sum of three sinusoids of
random frequency (0.05-0.5 Hz) and phase, scaled into the middle 90 % of the range (at most
±60° or ±5 cm around the file's pose when the range is wider or missing). The root segment moves
too (±20° and ±5 cm, equally smooth) unless ``root_motion=False``. Measurement noise is added per
frame: Gaussian position noise of ``noise_mm`` per axis, and a rotation ``R · exp(ω)`` with
``ω ~ N(0, noise_deg²)`` per axis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from kinid.errors import ConfigError, UnknownNameError
from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix
from kinid.model import TRACKER, KinematicModel
from kinid.recording import Recording
from kinid.report import joint_geometry

__all__ = ["simulate", "default_tracked_bodies", "smooth_signal"]

MAX_ANGLE = math.radians(60.0)
MAX_SLIDE = 0.05


def smooth_signal(rng: np.random.Generator, time: np.ndarray, channels: int) -> np.ndarray:
    """``(len(time), channels)`` smooth signals in ``[-1, 1]`` (sums of three sinusoids)."""
    freqs = rng.uniform(0.05, 0.5, size=(3, channels))
    phases = rng.uniform(0.0, 2 * np.pi, size=(3, channels))
    weights = rng.uniform(0.5, 1.0, size=(3, channels))
    wave = np.sin(2 * np.pi * freqs[None] * time[:, None, None] + phases[None])
    return (weights[None] * wave).sum(1) / weights.sum(0)[None]


def default_tracked_bodies(model: KinematicModel) -> list[str]:
    """Root bodies plus every body that a moving joint acts on."""
    out = []
    for name in model.frame_names:
        if model.frame_kind(name) in (TRACKER, "site"):
            continue
        moving = any(model.joint(j).ndof for j in model.frame_joint_names(name))
        if model.parent(name) is None or moving:
            out.append(name)
    return out


def _coordinates(model: KinematicModel, rng: np.random.Generator, time: np.ndarray) -> np.ndarray:
    ranges = model.joint_ranges().numpy()
    center = model.qpos0().numpy().copy()
    limit = np.zeros(model.n_dof)
    angular = np.zeros(model.n_dof, dtype=bool)
    for joint_name, joint in model.joints().items():
        for column in model.joint_columns(joint_name):
            angular[column] = joint.angular
    cap = np.where(angular, MAX_ANGLE, MAX_SLIDE)
    for d in range(model.n_dof):
        lo, hi = ranges[d]
        if np.isfinite(lo) and np.isfinite(hi) and hi - lo <= 2 * cap[d] / 0.9:
            center[d] = 0.5 * (lo + hi)
            limit[d] = 0.45 * (hi - lo)
        else:
            limit[d] = cap[d]
            if np.isfinite(lo) and np.isfinite(hi):
                center[d] = float(np.clip(center[d], lo + cap[d], hi - cap[d]))
    return center + limit * smooth_signal(rng, time, model.n_dof)


def _rotations(rotvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices of ``(m, 3)`` rotation vectors."""
    out = np.empty((len(rotvecs), 3, 3))
    for i, vec in enumerate(rotvecs):
        angle = float(np.linalg.norm(vec))
        axis = vec / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
        out[i] = np_quat_to_matrix(np_axis_angle_quat(axis, angle))
    return out


def simulate(
    model: KinematicModel,
    frames: int = 5000,
    *,
    rate: float = 100.0,
    noise_mm: float = 0.5,
    noise_deg: float = 0.2,
    seed: int = 0,
    track: Sequence[str] | None = None,
    root_motion: bool = True,
) -> tuple[Recording, dict, np.ndarray]:
    """A synthetic recording of ``model`` and its true joint geometry.

    Args:
        model: The true model.
        frames: Number of frames.
        rate: Frame rate in Hz (sets the time stamps and the motion's smoothness).
        noise_mm: Position noise standard deviation per axis, millimetres.
        noise_deg: Rotation noise standard deviation per axis, degrees.
        seed: Random seed.
        track: Bodies to record; :func:`default_tracked_bodies` when None.
        root_motion: Move the whole model in the world.

    Returns:
        ``(recording, truth, q)``: the recording (bodies named as in the model, each measured
        frame is the body's own frame), ``truth`` in ``report.json``'s format (``{"joints":
        ..., "simulation": ...}``) and the true ``(frames, n_dof)`` coordinates.

    Raises:
        ConfigError: Non-positive frames or rate, negative noise.
        UnknownNameError: A tracked body the model does not have.
    """
    if frames < 1 or rate <= 0 or noise_mm < 0 or noise_deg < 0:
        raise ConfigError("simulate: frames and rate must be > 0 and noise must be >= 0")
    bodies = list(track) if track else default_tracked_bodies(model)
    for name in bodies:
        if name not in model.frame_names:
            raise UnknownNameError("body", name, model.frame_names, context="--track")
    rng = np.random.default_rng(seed)
    time = np.arange(frames) / rate
    q = _coordinates(model, rng, time)
    with torch.no_grad():
        poses = {n: p.double().numpy() for n, p in model(torch.tensor(q), frames=bodies).items()}
    if root_motion:
        root_rot = _rotations(math.radians(20.0) * smooth_signal(rng, time, 3))
        root_pos = 0.05 * smooth_signal(rng, time, 3)
        motion = np.tile(np.eye(4), (frames, 1, 1))
        motion[:, :3, :3] = root_rot
        motion[:, :3, 3] = root_pos
        poses = {n: motion @ p for n, p in poses.items()}
    measured = {}
    for name, pose in poses.items():
        noisy = pose.copy()
        noisy[:, :3, 3] += rng.normal(0.0, noise_mm * 1e-3, size=(frames, 3))
        noise_rot = _rotations(rng.normal(0.0, math.radians(noise_deg), size=(frames, 3)))
        noisy[:, :3, :3] = pose[:, :3, :3] @ noise_rot
        measured[name] = noisy
    recording = Recording.from_arrays(measured, time, meta={"simulated": True})
    truth = {
        "joints": joint_geometry(model, {name: name for name in bodies}),
        "simulation": {
            "model": model.source or model.name,
            "frames": frames,
            "rate_hz": rate,
            "noise_mm": noise_mm,
            "noise_deg": noise_deg,
            "seed": seed,
            "tracked": bodies,
            "root_motion": root_motion,
        },
    }
    return recording, truth, q
