"""A robot calibration recorded while the arm moves: streamed readings on their own clock.

The arm follows a smooth random joint trajectory; its controller streams raw readings
``r = q - o`` at ``joint_hz`` on the robot's clock (the true time), and the instrument samples
the flange at ``tracker_hz`` on a clock that lags by ``time_offset_s``: a sample taken at true
time ``τ`` is stamped ``τ - δ``, so the reading that belongs to a frame stamped ``t`` is the
stream at ``t + δ`` (:mod:`kinid.identify.time_offsets`). The recording's frames are the
instrument's samples; its ``joints`` are the readings interpolated at the frames' stamps (what
an alignment that trusts the clocks gives) and its ``joint_streams`` the streams themselves.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from kinid.errors import ConfigError
from kinid.geometry import np_matrix_to_quat, np_rotvec_to_matrix
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.model.kinematic_model import KinematicModel
from kinid.recording.recording import Recording
from kinid.recording.streams import JointStream, sample
from kinid.tools.calibration_sim import MAX_SAMPLE_ANGLE, unknowns

__all__ = ["JOINT_TOPIC", "joint_trajectory", "simulate_moving_calibration"]

JOINT_TOPIC = "/joint_states"
"""The stream name of the simulated readings."""


def joint_trajectory(
    model: KinematicModel, times: np.ndarray, rng: np.random.Generator, max_speed: float = 0.6
) -> np.ndarray:
    """``(len(times), n_dof)`` a smooth random motion in the middle 90 % of each joint's range.

    Each coordinate is a sum of three sinusoids of 0.03-0.15 Hz and random phase, scaled so
    that it sweeps most of its range; its speed stays below about ``max_speed`` (rad/s or m/s).
    """
    ranges = model.joint_ranges().numpy()
    centre = model.qpos0().numpy()
    low = np.maximum(np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], -np.inf), centre - 2.0)
    high = np.minimum(np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], np.inf), centre + 2.0)
    low, high = (
        np.maximum(low, centre - MAX_SAMPLE_ANGLE),
        np.minimum(high, centre + MAX_SAMPLE_ANGLE),
    )
    middle, half = 0.5 * (low + high), 0.45 * (high - low)
    freqs = rng.uniform(0.03, 0.15, size=(3, model.n_dof))
    phases = rng.uniform(0.0, 2 * np.pi, size=(3, model.n_dof))
    weights = rng.uniform(0.5, 1.0, size=(3, model.n_dof))
    weights /= weights.sum(0)
    speed = (2 * np.pi * freqs * weights).sum(0) * half  # the largest possible speed
    half = half * np.minimum(1.0, max_speed / speed)
    wave = np.sin(2 * np.pi * freqs[None] * times[:, None, None] + phases[None])
    return middle + half * (weights[None] * wave).sum(1)


def simulate_moving_calibration(
    truth: KinematicModel,
    flange: str,
    duration_s: float = 30.0,
    *,
    tracker_hz: float = 200.0,
    joint_hz: float = 500.0,
    time_offset_s: float = 0.015,
    offsets_deg: float = 1.0,
    measure: str = "point",
    noise_mm: float = 0.05,
    noise_deg: float = 0.2,
    seed: int = 0,
) -> tuple[Recording, dict]:
    """A moving calibration of ``truth``: the instrument's frames and the streamed readings.

    Args:
        truth: The true robot.
        flange: The measured link.
        duration_s: Length of the recording (seconds).
        tracker_hz: The instrument's rate.
        joint_hz: The joint states' rate.
        time_offset_s: The true offset ``δ`` (seconds): a frame stamped ``t`` belongs with the
            readings at ``t + δ``.
        offsets_deg: The readings' true offsets are uniform in ``±offsets_deg``.
        measure: ``point`` (a laser tracker's reflector) or ``pose`` (a motion-capture body).
        noise_mm: Position noise per axis (mm).
        noise_deg: Rotation noise per axis (deg), for ``pose``.
        seed: Random seed.

    Returns:
        ``(recording, truth)`` as :func:`kinid.tools.calibration_sim.simulate_calibration`
        gives them, the truth also with ``time_offset_s``.

    Raises:
        ConfigError: An unknown ``measure``, or rates or a duration that are not positive.
    """
    if measure not in ("pose", "point") or min(duration_s, tracker_hz, joint_hz) <= 0:
        raise ConfigError("simulate_moving_calibration: measure pose or point, positive rates")
    rng = np.random.default_rng(seed)
    offsets, registration, tracker = unknowns(truth, measure, offsets_deg, rng)
    motion = np.random.default_rng([seed, 1])
    joint_times = np.arange(0.0, duration_s, 1.0 / joint_hz)
    sampled = np.arange(0.0, duration_s, 1.0 / tracker_hz)  # the instruments' true times
    q_joint = joint_trajectory(truth, joint_times, motion)
    motion = np.random.default_rng([seed, 1])
    q_true = joint_trajectory(truth, sampled, motion)
    with torch.no_grad():
        world = truth(torch.tensor(q_true), frames=[flange])[flange].double().numpy()
    measured_pose = registration @ world @ tracker
    noisy = measured_pose.copy()
    noisy[:, :3, 3] += rng.normal(0.0, 1e-3 * noise_mm, size=(sampled.size, 3))
    stamps = sampled - time_offset_s  # the instrument's clock lags
    poses, points = {}, {}
    if measure == "pose":
        turn = np_rotvec_to_matrix(rng.normal(0.0, math.radians(noise_deg), size=(sampled.size, 3)))
        noisy[:, :3, :3] = measured_pose[:, :3, :3] @ turn
        poses[flange] = noisy
    else:
        points[flange] = noisy[:, :3, 3]
    origin = stamps[0]
    streams, joints = {}, {}
    for k, name in enumerate(truth.joint_names):
        stream = JointStream(joint_times - origin, q_joint[:, k] - offsets[k], JOINT_TOPIC)
        streams[name] = stream
        joints[name] = sample(stream, stamps - origin)[0]  # as the clocks say
    recording = Recording.from_arrays(
        poses,
        stamps - origin,
        points=points,
        joints=joints,
        joint_streams=streams,
        meta={"simulated": True, "time_offset_s": time_offset_s},
    )
    framed = truth.__class__(truth.to_spec())
    tracked = {
        flange: framed.add_tracker(
            flange, pos=tracker[:3, 3], quat=np_matrix_to_quat(tracker[:3, :3])
        )
    }
    zero = torch.tensor(offsets)
    return recording, {
        "offsets": offsets,
        "q": q_true,
        "registration": registration,
        "tracker": tracker,
        "time_offset_s": time_offset_s,
        "joints": joint_geometry(framed, tracked, registration, zero),
    }
