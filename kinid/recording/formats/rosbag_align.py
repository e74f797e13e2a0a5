"""The ``rosbag`` format's alignment: every stream of a bag on the reference body's stamps.

See :mod:`kinid.recording.formats.rosbag` for the rules (the reference, interpolation, gaps,
``/tf_static``). Each stream is cleaned (:func:`.rosbag_checks.cleaned`) and aligned in turn;
the arrays made are the recording's own (frames × bodies) and the streams' buffers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kinid.errors import DataError
from kinid.geometry import np_quat_to_matrix
from kinid.recording.formats import rosbag_checks as checks
from kinid.recording.formats.rosbag_streams import JOINT, POINT, POSE, Stream
from kinid.recording.recording import Recording
from kinid.recording.streams import JointStream

__all__ = ["aligned", "GAP_PERIODS"]

GAP_PERIODS = 3.0
"""A body is not interpolated across a gap longer than this many of its median periods."""


def _slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Row-wise slerp of unit quaternions ``a`` → ``b`` by ``t`` in [0, 1]."""
    dot = np.sum(a * b, axis=1)
    b = np.where(dot[:, None] < 0, -b, b)
    dot = np.abs(dot).clip(-1.0, 1.0)
    angle = np.arccos(dot)
    small = angle < 1e-9
    sin = np.where(small, 1.0, np.sin(angle))
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * angle) / sin)
    wb = np.where(small, t, np.sin(t * angle) / sin)
    out = wa[:, None] * a + wb[:, None] * b
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _cleaned(streams: dict[str, Stream], path: Path):
    """Each stream's stamps and rows (:func:`.rosbag_checks.cleaned`), and what was done."""
    data, done = {}, {}
    for name, s in streams.items():
        stamps, values, done[name] = checks.cleaned(*s.arrays(), s.kind)
        if np.isnan(values).all():
            what = name.removeprefix("joint ") if s.kind == JOINT else f"body {name!r}"
            raise DataError(
                f"topic {s.topic}: {what} has no usable message (every one NaN/inf "
                "or a zero quaternion)",
                path=path,
            )
        data[name] = stamps, values
    return data, done


def aligned(streams: dict[str, Stream], path: Path) -> Recording:
    """The recording of ``streams`` (read from the bag at ``path``) on the reference's stamps.

    The streams are emptied. ``meta`` holds the reference, the first stamp, the gap rule, the
    alignment per body and ``done`` (what :func:`.rosbag_checks.cleaned` did, per stream).

    Raises:
        DataError: A body or joint with no usable message, or one whose messages do not overlap
            the reference's in time (naming its topic).
    """
    data, done = _cleaned(streams, path)
    placed = [n for n, s in streams.items() if s.kind == POSE] or [
        n for n, s in streams.items() if s.kind == POINT
    ]
    moving = [n for n in placed if not streams[n].static] or placed
    reference = max(moving, key=lambda n: (len(data[n][0]), -sorted(moving).index(n)))
    grid = data[reference][0]
    poses: dict[str, np.ndarray] = {}
    points: dict[str, np.ndarray] = {}
    joints: dict[str, np.ndarray] = {}
    streams_of: dict[str, JointStream] = {}
    alignment: dict[str, dict] = {}
    for name in list(data):
        stamps, values = data.pop(name)  # freed once aligned
        stream = streams[name]
        if name != reference:  # a missing sample: interpolated around, or a gap
            usable = ~np.isnan(values).any(axis=1)
            stamps, values = stamps[usable], values[usable]
        periods = np.diff(stamps)
        median = float(np.median(periods)) if periods.size else 0.0
        stats = {
            "topic": stream.topic,
            "messages": int(stamps.size),
            "rate_hz": round(1e9 / median, 3) if median > 0 else None,
        }
        if name == reference and not stream.static:
            rows = values  # its own stamps are the frames
            stats.update(aligned_frames=int(grid.size), gap_frames=0, outside_frames=0)
        elif stream.static or name == reference:
            rows = np.full((grid.size, values.shape[1]), np.nan)
            rows[:] = values[-1] if stream.static else values
            stats.update(aligned_frames=int(grid.size), gap_frames=0, outside_frames=0)
        else:
            if stamps[-1] < grid[0] or stamps[0] > grid[-1]:
                raise DataError(
                    f"topic {stream.topic}: "
                    + (name if stream.kind == JOINT else f"body {name!r}")
                    + " has no message while the reference "
                    f"{streams[reference].topic} records (their times do not overlap)",
                    path=path,
                )
            rows, counts = _interpolated(stamps, values, grid, median, stream.kind == POSE)
            stats.update(counts)
        if stream.kind == POSE:
            poses[name] = _matrices(rows)
        elif stream.kind == POINT:
            points[name] = rows
        else:
            name = name.removeprefix("joint ")
            joints[name] = rows[:, 0]
            seconds = (stamps - grid[0]) / 1e9
            streams_of[name] = JointStream(seconds, values[:, 0], stream.topic)
        alignment[name if stream.kind != JOINT else f"joint:{name}"] = stats
    time = (grid - grid[0]) / 1e9
    meta = {
        "reference": streams[reference].topic,
        "start_stamp_ns": int(grid[0]),
        "gap_periods": GAP_PERIODS,
        "alignment": alignment,
        "done": done,
    }
    return Recording.from_arrays(
        poses,
        time,
        source=path,
        units="m",
        meta=meta,
        points=points,
        joints=joints,
        joint_streams=streams_of,
    )


def _interpolated(
    stamps: np.ndarray, values: np.ndarray, grid: np.ndarray, median: float, pose: bool
) -> tuple[np.ndarray, dict[str, int]]:
    """``values`` (at ``stamps``) at the frames ``grid`` ``(frames, width)``, and frame counts.

    Positions and readings linearly, the quaternions of a ``pose`` by slerp; never across a gap
    longer than :data:`GAP_PERIODS` ``median`` periods nor outside the stream's first and last
    stamps (NaN rows there).
    """
    rows = np.full((grid.size, values.shape[1]), np.nan)
    inside = (grid >= stamps[0]) & (grid <= stamps[-1])
    after = np.searchsorted(stamps, grid[inside], side="left").clip(1, stamps.size - 1)
    exact = stamps[after] == grid[inside]
    before = np.where(exact, after, after - 1)
    span = (stamps[after] - stamps[before]).astype(np.float64)
    gap = span > GAP_PERIODS * median if median > 0 else np.zeros_like(exact)
    t = np.where(span > 0, (grid[inside] - stamps[before]) / np.where(span > 0, span, 1), 0)
    blend = values[before] + t[:, None] * (values[after] - values[before])
    if pose:
        blend[:, 3:] = _slerp(values[before, 3:], values[after, 3:], t)
    blend[gap] = np.nan
    rows[inside] = blend
    counts = {
        "aligned_frames": int((~gap).sum()),
        "gap_frames": int(gap.sum()),
        "outside_frames": int((~inside).sum()),
    }
    return rows, counts


def _matrices(rows: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses of (n, 7) rows ``x y z qw qx qy qz`` (NaN rows stay NaN)."""
    out = np.zeros((rows.shape[0], 4, 4))
    out[:, :3, :3] = np_quat_to_matrix(rows[:, 3:])
    out[:, :3, 3] = rows[:, :3]
    out[:, 3, 3] = 1.0
    out[np.isnan(rows).any(axis=1)] = np.nan
    return out
