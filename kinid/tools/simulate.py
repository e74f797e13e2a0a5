"""Synthetic recordings from a model's own geometry (known truth for tests and benchmarks).

Every DOF follows a smooth random motion inside its joint range: a sum of three sinusoids of
random frequency (0.05-0.5 Hz) and phase, scaled into the middle 90 % of the range (at most
±60° or ±5 cm around the file's pose when the range is wider or missing). The root segment moves
too (±20° and ±5 cm, equally smooth) unless ``root_motion=False``. Measurement noise is added per
frame: Gaussian position noise of ``noise_mm`` per axis, and a rotation ``R · exp(ω)`` with
``ω ~ N(0, noise_deg²)`` per axis.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
import torch

from kinid.errors import ConfigError, UnknownNameError
from kinid.geometry import (
    np_axis_angle_quat,
    np_matrix_to_quat,
    np_quat_to_matrix,
    np_rotvec_to_matrix,
    pose_matrix,
)
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.model.joint_type import ROTATION, TRANSLATION
from kinid.model.kinematic_model import TRACKER, KinematicModel
from kinid.recording.recording import Recording

__all__ = ["simulate", "perturb", "default_tracked_bodies", "random_rotation", "smooth_signal"]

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
        kinds = joint.dof_kinds()
        for k, column in enumerate(model.joint_columns(joint_name)):
            angular[column] = kinds[k] == ROTATION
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


def random_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """``(4, 4)``: a rotation about a random axis by up to ``max_deg`` (uniform), no shift."""
    axis = rng.normal(size=3)
    angle = math.radians(max_deg) * rng.uniform(0.0, 1.0)
    return pose_matrix(np.zeros(3), np_axis_angle_quat(axis / np.linalg.norm(axis), angle))


def _random_offset(rng: np.random.Generator, max_deg: float, max_mm: float) -> np.ndarray:
    offset = random_rotation(rng, max_deg)
    direction = rng.normal(size=3)
    offset[:3, 3] = 1e-3 * max_mm * rng.uniform(0.0, 1.0) * direction / np.linalg.norm(direction)
    return offset


def _gaps(rng: np.random.Generator, frames: int, share: float) -> np.ndarray:
    """A boolean mask of about ``share`` of the frames, in gaps of 5-50 frames."""
    mask = np.zeros(frames, dtype=bool)
    while mask.mean() < share:
        length = int(rng.integers(5, 51))
        start = int(rng.integers(0, max(frames - length, 1)))
        mask[start : start + length] = True
    return mask


def perturb(model: KinematicModel, degrees: float, mm: float, seed: int = 0) -> KinematicModel:
    """A start model: a copy with its joint lines tilted and moved.

    Every axis of every joint's lines (:meth:`kinid.JointType.lines`) is tilted by ``degrees``
    in a random direction and every point the motion depends on (not a slide's) moved by ``mm``
    in a random direction (seeded), which is what a user starts an identification from. Lines
    that share a point (intersecting axes) keep sharing it: the point moves once.
    """
    rng = np.random.default_rng(seed)
    start = copy.deepcopy(model)
    for joint in start.joints().values():
        moved: list[tuple[np.ndarray, np.ndarray]] = []  # (point before, point after)
        for k, line in enumerate(joint.lines()):
            axis, point = line.axis, line.point
            if axis is not None:
                normal = np.cross(axis, rng.normal(size=3))
                normal /= np.linalg.norm(normal)
                tilt = np_quat_to_matrix(np_axis_angle_quat(normal, math.radians(degrees)))
                axis = tilt @ axis
            if line.kind != TRANSLATION:
                shared = [after for before, after in moved if np.array_equal(before, point)]
                if shared:
                    point = shared[0]
                else:
                    shift = rng.normal(size=3)
                    point_moved = point + 1e-3 * mm * shift / np.linalg.norm(shift)
                    moved.append((point, point_moved))
                    point = point_moved
            joint.set_line(k, axis, point)
    return start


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
    dropout: float = 0.0,
    tracker_offsets: bool = False,
    max_offset_deg: float = 25.0,
    max_offset_mm: float = 30.0,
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
        dropout: Share of frames each body is missing, in gaps of 5-50 frames.
        tracker_offsets: Record each body through an unknown cluster frame: a random rotation
            of up to ``max_offset_deg`` and offset of up to ``max_offset_mm`` from the body frame.
        max_offset_deg: Largest tracker rotation.
        max_offset_mm: Largest tracker offset.

    Returns:
        ``(recording, truth, q)``: the recording (bodies named as in the model), ``truth`` in
        ``report.json``'s format (``{"joints": ..., "simulation": ...}``, the joints expressed in
        the measured frames, so with tracker offsets in the cluster frames) and the true
        ``(frames, n_dof)`` coordinates.

    Raises:
        ConfigError: Non-positive frames or rate, negative noise.
        UnknownNameError: A tracked body the model does not have.
    """
    if frames < 1 or rate <= 0 or noise_mm < 0 or noise_deg < 0:
        raise ConfigError("simulate: frames and rate must be > 0 and noise must be >= 0")
    if not 0.0 <= dropout < 1.0:
        raise ConfigError("simulate: --dropout must be in [0, 1)")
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
        root_rot = np_rotvec_to_matrix(math.radians(20.0) * smooth_signal(rng, time, 3))
        root_pos = 0.05 * smooth_signal(rng, time, 3)
        motion = np.tile(np.eye(4), (frames, 1, 1))
        motion[:, :3, :3] = root_rot
        motion[:, :3, 3] = root_pos
        poses = {n: motion @ p for n, p in poses.items()}
    offsets = {}
    if tracker_offsets:  # own random stream: the motion and noise of a seed do not change
        offset_rng = np.random.default_rng([seed, 1])
        for name in bodies:
            offsets[name] = _random_offset(offset_rng, max_offset_deg, max_offset_mm)
            poses[name] = poses[name] @ offsets[name]
    measured = {}
    for name, pose in poses.items():
        noisy = pose.copy()
        noisy[:, :3, 3] += rng.normal(0.0, noise_mm * 1e-3, size=(frames, 3))
        noise_rot = np_rotvec_to_matrix(rng.normal(0.0, math.radians(noise_deg), size=(frames, 3)))
        noisy[:, :3, :3] = pose[:, :3, :3] @ noise_rot
        measured[name] = noisy
    if dropout > 0:
        gap_rng = np.random.default_rng([seed, 2])
        for name in bodies:
            measured[name][_gaps(gap_rng, frames, dropout)] = np.nan
    recording = Recording.from_arrays(measured, time, meta={"simulated": True})
    frames_model, tracked = model, {name: name for name in bodies}
    if offsets:
        frames_model = copy.deepcopy(model)
        for name, offset in offsets.items():
            tracked[name] = frames_model.add_tracker(
                name, pos=offset[:3, 3], quat=np_matrix_to_quat(offset[:3, :3])
            )
    truth = {
        "joints": joint_geometry(frames_model, tracked),
        "simulation": {
            "model": model.source or model.name,
            "frames": frames,
            "rate_hz": rate,
            "noise_mm": noise_mm,
            "noise_deg": noise_deg,
            "seed": seed,
            "tracked": bodies,
            "root_motion": root_motion,
            "dropout": dropout,
            "tracker_offsets": {n: o.tolist() for n, o in offsets.items()},
        },
    }
    return recording, truth, q
