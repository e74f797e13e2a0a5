"""Joint readings as they were streamed: their own time stamps, before alignment to the frames.

A ROS bag's ``/joint_states`` comes at its own rate (500 Hz from a Franka arm) and on its own
clock; the recording's frames are the reference instrument's samples (a tracker at 200 Hz). The
reader interpolates each reading at the frames' times for :attr:`Recording.joints`, and keeps the
stream itself as a :class:`JointStream`, so that the calibration can estimate a **time offset**
between the joint readings and the instrument and sample the readings again where they belong
(:func:`sample`): the reading that goes with a frame stamped ``t`` is the stream at ``t + δ``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["GAP_PERIODS", "JointStream", "frame_streams", "sample"]

GAP_PERIODS = 3.0
"""A reading is not interpolated across a gap longer than this many of its median periods."""


@dataclass(frozen=True)
class JointStream:
    """One joint's readings at their own time stamps.

    Attributes:
        times: ``(k,)`` increasing time stamps in seconds, on the recording's time axis (its
            frame times' origin).
        values: ``(k,)`` readings (radians or metres).
        stream: The stream the readings came in (a ROS topic such as ``/joint_states``):
            readings of one stream share one clock, so one time offset.
    """

    times: np.ndarray
    values: np.ndarray
    stream: str

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        values = np.asarray(self.values, dtype=np.float64).reshape(-1)
        if times.shape != values.shape:
            raise ValueError(f"{times.shape[0]} stamps but {values.shape[0]} readings")
        keep = np.isfinite(times) & np.isfinite(values)
        times, values = times[keep], values[keep]
        if times.size and np.any(np.diff(times) <= 0):
            raise ValueError("stream time stamps must increase")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    @property
    def median_period(self) -> float:
        """The median time between two readings (0 with fewer than two)."""
        return float(np.median(np.diff(self.times))) if self.times.size > 1 else 0.0


def _rates(stream: JointStream) -> np.ndarray:
    """``(k,)`` the reading's rate of change at each stamp (central differences)."""
    times, values = stream.times, stream.values
    if times.size < 2:
        return np.zeros_like(values)
    return np.gradient(values, times)


def sample(stream: JointStream, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The readings and their rates (per second) at ``times``, linearly interpolated.

    NaN outside the stream's first and last stamp and inside a gap longer than
    :data:`GAP_PERIODS` of its median period. The rate is the central-difference derivative at
    the stamps, interpolated likewise, so it is continuous where the readings are smooth.
    """
    times = np.asarray(times, dtype=np.float64)
    values = np.full(times.shape, np.nan)
    rates = np.full(times.shape, np.nan)
    stamps = stream.times
    if stamps.size == 0:
        return values, rates
    if stamps.size == 1:
        at = np.isclose(times, stamps[0], rtol=0.0, atol=1e-12)
        values[at], rates[at] = stream.values[0], 0.0
        return values, rates
    inside = (times >= stamps[0]) & (times <= stamps[-1])
    after = np.searchsorted(stamps, times[inside], side="right").clip(1, stamps.size - 1)
    before = after - 1
    span = stamps[after] - stamps[before]
    gap = span > GAP_PERIODS * stream.median_period
    t = (times[inside] - stamps[before]) / span
    slope = _rates(stream)
    blend = stream.values[before] + t * (stream.values[after] - stream.values[before])
    rate = slope[before] + t * (slope[after] - slope[before])
    blend[gap], rate[gap] = np.nan, np.nan
    values[inside], rates[inside] = blend, rate
    return values, rates


def frame_streams(
    joints: Mapping[str, np.ndarray], time: np.ndarray, stream: str = "frames"
) -> dict[str, JointStream]:
    """Readings given at the frames (npz, CSV) as streams sampled at the frame times."""
    return {name: JointStream(time, values, stream) for name, values in joints.items()}
