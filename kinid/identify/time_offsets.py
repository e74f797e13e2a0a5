"""Time offsets between the joint readings and the instrument, estimated from the motion.

A robot's joint states and an external instrument (a laser tracker, a motion-capture system)
stream on their own clocks. The recording's frames are the instrument's samples; the reading
that belongs to a frame stamped ``t`` is its stream at ``t + δ``, with one unknown offset ``δ``
per stream of readings (a ROS ``JointState`` topic). While the robot dwells the offset does not
matter; while it moves, a 15 ms offset at 1 rad/s is a 15 mrad error in every joint.

The refinement estimates ``δ`` with the geometry: the readings are sampled at ``t + δ₀`` (the
current estimate) with their rates of change ``ṙ``, and ``δ = δ₀ + ε`` enters the model as
``r(t + δ₀) + ε · ṙ(t + δ₀)`` (:class:`kinid.identify.readings.JointReadings`); after each
refinement the readings are sampled again at the new ``δ₀`` (:func:`resample`) and the fit
polished, until ``ε`` is negligible, so the linearisation leaves no error behind. Its standard
error comes from the refinement's covariance like every other parameter's.

Which runs estimate it (``--time-offset``): ``auto`` (the default) when the joint readings came
as streams of their own (a ROS bag's ``JointState`` topics: :attr:`Recording.joint_streams`)
that move smoothly while the instrument records (:func:`moving_streams`); ``on`` also for
readings given at the frames (an npz's, a CSV's: they are then interpolated between frames, and
an error without time stamps); ``off`` never.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.errors import ConfigError
from kinid.recording.recording import Recording
from kinid.recording.streams import JointStream, frame_streams, sample

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = [
    "TIME_OFFSET_MODES",
    "MOVING_RATE",
    "MAX_OFFSET_S",
    "reading_streams",
    "moving_streams",
    "time_streams",
    "resample",
    "time_offsets_report",
]

TIME_OFFSET_MODES = ("auto", "on", "off")
"""Values of ``--time-offset``."""
MOVING_RATE = 0.01
"""A stream moves when a reading changes faster than this (rad/s or m/s) in at least
:data:`MOVING_SHARE` of the frames."""
MOVING_SHARE = 0.1
SMOOTH_RATIO = 0.5
SMOOTH_SHARE = 0.9
MAX_OFFSET_S = 0.5
"""The largest time offset the refinement may reach (seconds): beyond it the estimate is an
error (the streams would not overlap as recorded)."""
CONVERGED_S = 1e-6
"""A time offset whose last linearised step is below this (seconds) needs no further pass."""
MAX_PASSES = 4
"""Most resample-and-polish passes after the first refinement."""


def reading_streams(recording: Recording) -> dict[str, JointStream]:
    """Every joint reading as a stream: as streamed (a bag's), else sampled at the frames."""
    if recording.time is None:
        return dict(recording.joint_streams)
    given = frame_streams(recording.joints, recording.time)
    return {name: recording.joint_streams.get(name, given[name]) for name in recording.joints}


def _smooth(stream: JointStream) -> bool:
    """Whether the stream samples its motion densely: steps change little from one to the next.

    A recording of separate poses (one frame per dwell) jumps from pose to pose, and its rates
    between them are not a motion's: no time offset can be read from it.
    """
    steps = np.diff(stream.values)
    moving = np.abs(steps / np.diff(stream.times)) > MOVING_RATE
    if steps.size < 3 or not moving.any():
        return False
    change = np.abs(np.diff(steps))
    scale = np.maximum(np.abs(steps[:-1]), np.abs(steps[1:]))
    both = moving[:-1] | moving[1:]
    return bool(np.mean(change[both] <= SMOOTH_RATIO * scale[both]) >= SMOOTH_SHARE)


def moving_streams(recording: Recording, names: list[str] | None = None) -> list[str]:
    """The streams whose readings move smoothly while the frames are recorded (sorted).

    A stream counts when one of its readings changes faster than :data:`MOVING_RATE` in at
    least :data:`MOVING_SHARE` of the frames and samples that motion densely (its steps change
    by at most :data:`SMOOTH_RATIO` of themselves from one to the next in
    :data:`SMOOTH_SHARE` of the moving samples). ``names``: only these readings (the model's
    coordinates) count; None: every reading.
    """
    if recording.time is None:
        return []
    moving = set()
    streams = reading_streams(recording)
    for name, stream in streams.items():
        if names is not None and name not in names:
            continue  # a reading left out (a joint the model does not have) says nothing
        _, rates = sample(stream, recording.time)
        fast = np.abs(np.nan_to_num(rates)) > MOVING_RATE
        if fast.mean() >= MOVING_SHARE and _smooth(stream):
            moving.add(stream.stream)
    return sorted(moving)


def time_streams(recording: Recording, mode: str, read: list[str]) -> dict[str, str] | None:
    """Read coordinate → its stream when the run estimates time offsets, else None.

    Raises:
        ConfigError: ``mode`` is ``on`` and the recording has no time stamps or no readings.
    """
    if mode not in TIME_OFFSET_MODES:
        raise ConfigError(f"--time-offset {mode!r}: not one of {', '.join(TIME_OFFSET_MODES)}")
    if mode == "off" or not read:
        if mode == "on" and not read:
            raise ConfigError("--time-offset on needs joint readings; the recording has none")
        return None
    if recording.time is None:
        if mode == "on":
            raise ConfigError(
                "--time-offset on needs time stamps; "
                f"{recording.source or 'the recording'} has none"
            )
        return None
    streams = reading_streams(recording)
    if mode == "auto" and not (set(read) & set(recording.joint_streams)):
        return None  # readings given at the frames (npz, CSV): their clock is the frames'
    if mode == "auto" and not moving_streams(recording, list(read)):
        return None  # static dwells: the offset does not matter and the data cannot give it
    return {name: streams[name].stream for name in read}


def resample(recording: Recording, readings, n_dof: int) -> tuple[np.ndarray, np.ndarray]:
    """``(m, n_dof)`` readings and rates sampled at the frame times plus each stream's offset.

    Args:
        recording: The recording (its time stamps and reading streams).
        readings: The chain's :class:`kinid.identify.readings.JointReadings` (with streams).
        n_dof: Columns of q.
    """
    streams = reading_streams(recording)
    base = readings.time_base.double().cpu().numpy()
    values = np.full((recording.n_frames, n_dof), np.nan)
    rates = np.full((recording.n_frames, n_dof), np.nan)
    for column, name in zip(readings.columns, readings.names, strict=True):
        shift = base[readings.streams.index(readings.stream_of(name))]
        values[:, column], rates[:, column] = sample(streams[name], recording.time + shift)
    return values, rates


def fold_step(run: IdentifyRun) -> float:
    """Move the linearised offset step into the readings' sampling; return its largest size.

    The readings' ``time_base`` grows by ``time_offset``, which returns to 0, and the dataset's
    readings and rates are sampled again there.

    Raises:
        ConfigError: An offset beyond :data:`MAX_OFFSET_S` (the streams do not overlap so).
    """
    readings = run.chain.readings
    with torch.no_grad():
        step = readings.time_offset.detach().double().cpu().clone()
        total = readings.time_base + step
        if bool((total.abs() > MAX_OFFSET_S).any()):
            where = ", ".join(
                f"{s} {1e3 * t:+.1f} ms"
                for s, t in zip(readings.streams, total.tolist(), strict=True)
            )
            raise ConfigError(
                f"the joint readings' time offsets ({where}) are beyond ±{1e3 * MAX_OFFSET_S:g} ms:"
                " the readings and the instrument do not record the same motion there; check the "
                "clocks, or --time-offset off"
            )
        readings.time_base.copy_(total)
        readings.time_offset.zero_()
    run.dataset.resample_readings(run.chain)
    return float(step.abs().max()) if step.numel() else 0.0


def time_offsets_report(run: IdentifyRun) -> dict | None:
    """``{stream: {"offset_ms", "std_ms", "frames_read"}}``, or None without time offsets.

    The std is the refinement's (None without one, ``inf`` when the data do not determine the
    offset: the readings hardly move).
    """
    readings = run.chain.readings
    if readings is None or not readings.streams:
        return None
    std = _std(run)
    out = {}
    for k, (stream, offset) in enumerate(readings.time_offsets().items()):
        out[stream] = {
            "offset_ms": 1e3 * offset,
            "std_ms": None if std is None else 1e3 * std[k],
        }
    return out


def _std(run: IdentifyRun) -> list[float] | None:
    outcome = run.refinement
    if outcome is None or outcome.covariance is None:
        return None
    target = run.chain.readings.time_offset
    start = 0
    for param in run.geometry:
        if param is target:
            break
        start += param.numel()
    else:
        return None
    cov = outcome.covariance.detach().double().cpu()
    out = []
    for k in range(target.numel()):
        index = start + k
        variance = float(cov[index, index])
        free = outcome.null_space
        if free is not None and free.shape[1] and float(free[index].norm()) > 1e-6:
            out.append(math.inf)
        else:
            out.append(math.sqrt(max(variance, 0.0)))
    return out
