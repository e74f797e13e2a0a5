"""The ``rosbag`` recording format: ROS 1 ``.bag`` files and ROS 2 bags (sqlite3 and MCAP).

Read through `rosbags <https://pypi.org/project/rosbags/>`_ (pure Python, no ROS install; the
``ros`` extra: ``pip install 'kinid[ros]'``). A ROS 2 bag is its directory (with
``metadata.yaml``), or the ``.db3`` / ``.mcap`` file in it.

Bodies:

- every topic of ``geometry_msgs/PoseStamped``, ``PoseWithCovarianceStamped`` or
  ``TransformStamped`` is a body named like the topic (``/flange_pose``);
- every child frame of ``tf2_msgs/TFMessage`` topics (``/tf``, ``/tf_static``) is a body named
  like the frame (``flange``), posed relative to its parent frame.

- every topic of ``geometry_msgs/PointStamped`` is a body measured by position only (a laser
  tracker's reflector), named like the topic;
- every joint named in a ``sensor_msgs/JointState`` topic is a joint reading named like the
  joint (its ``position``).

Rename them with ``--map TOPIC=BODY`` / ``--map FRAME=BODY`` (joint readings with
``--map NAME=COORDINATE``). Every body must be posed in one frame (the ``frame_id`` of the pose
and point topics and the parent of the tf frames); several are an error naming them, except
that when the pose and point topics share one frame, tf frames posed in others (a robot's own tf
tree) are left out and listed in ``meta["tf_frames_left_out"]``. A ``JointState`` message with
no positions (a driver publishing only efforts) gives no reading. Stamps are
the messages' ``header.stamp`` (the bag's receive time where a publisher left it zero). Other
topics are listed in ``meta["topics"]`` and not read.

Hostile bags (:mod:`.rosbag_checks`): stamps going backwards are sorted and, of messages sharing
a stamp, one is kept; a NaN/inf value (an unhomed joint's position, a tracker that lost its
target) or an all-zero quaternion (an unset pose) is a missing sample of its topic; what was
done is said in ``meta["bag_checks"]`` (one line in ``kinid data``), as are message counts that
differ from the bag's own (a ``metadata.yaml`` that lies). A topic whose type changes, a message
that does not deserialize, and a topic whose listed messages cannot be read are errors naming
the topic.

Alignment: the pose body with the most messages is the reference (a point body when there is
no pose); its stamps are the recording's frames. Every other body and joint is interpolated
there (positions and joint readings linearly, rotations by slerp), never across a gap longer
than :data:`GAP_PERIODS` of its own median message period, nor outside its first and last
message (those frames are missing); a ``/tf_static`` frame holds at every frame. The joint
readings are also kept as streamed (:attr:`Recording.joint_streams`, one stream per
``JointState`` topic), so a calibration can estimate their time offset to the reference.
``meta["alignment"]`` gives, per body, its messages, rate, and the frames it was aligned to, left
missing in a gap, and left missing outside its time span. A body whose messages do not overlap the
reference's in time is an error naming its topic, as are a body with no usable message, a bag
without any pose topic (listing the topics it has) and a bag rosbags cannot read (a truncated
file, a chunk whose CRC does not match, a storage file missing from its directory).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kinid.errors import DataError
from kinid.geometry import np_quat_to_matrix
from kinid.recording.formats import rosbag_checks as checks
from kinid.recording.recording import Recording
from kinid.recording.streams import JointStream

__all__ = ["read_rosbag", "bag_location", "GAP_PERIODS", "POSE_TYPES"]

GAP_PERIODS = 3.0
"""A body is not interpolated across a gap longer than this many of its median periods."""
POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
)
"""Message types read as one body per topic."""
TF_TYPE = "tf2_msgs/msg/TFMessage"
POINT_TYPE = "geometry_msgs/msg/PointStamped"
JOINT_TYPE = "sensor_msgs/msg/JointState"
POSE, POINT, JOINT = "pose", "point", "joint"
"""Kinds of stream: 7 values (x y z qw qx qy qz), 3 (x y z), 1 (a joint position)."""


@dataclass
class _Stream:
    """One body's poses or points, or one joint's readings: stamps (ns) and value rows."""

    topic: str
    frame: str | None
    static: bool = False
    stamps: list[int] = field(default_factory=list)
    poses: list[tuple] = field(default_factory=list)
    kind: str = POSE
    tf: bool = False
    """A frame of a ``TFMessage`` topic (``/tf``, ``/tf_static``)."""


def bag_location(path: Path) -> Path | None:
    """The bag to open for ``path`` (a ``.bag`` file, a ROS 2 bag directory or a file in one)."""
    if path.is_dir():
        return path if (path / "metadata.yaml").is_file() else None
    if path.suffix.lower() == ".bag":
        return path
    if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return None


def _as_ros2_if_a_directory(reader, bag: Path):
    """``reader`` (rosbags' AnyReader of ``bag``) reading a directory as ROS 2, whatever its name.

    AnyReader takes a directory ``cal.bag`` for a ROS 1 file; its readers open when it is entered.
    """
    if bag.is_dir() and not reader.is2:
        from rosbags.rosbag2 import Reader

        reader.is2, reader.readers = True, [Reader(bag)]
    return reader


def _stamp(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _pose(position, rotation) -> tuple:
    return (
        float(position.x),
        float(position.y),
        float(position.z),
        float(rotation.w),
        float(rotation.x),
        float(rotation.y),
        float(rotation.z),
    )


def read_rosbag(path: Path, *, units: str | None = None) -> Recording:
    """Read the pose topics and tf frames of a ROS bag (see the module docstring).

    Raises:
        DataError: rosbags is not installed, the bag cannot be read, it has no pose topic, its
            bodies are posed in several frames, or a body does not overlap the reference in time.
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DataError(
            "reading ROS bags needs the rosbags package: pip install 'kinid[ros]'", path=path
        ) from None
    if units is not None and units != "m":
        raise DataError(f"ROS bags are in metres; --units {units} does not apply", path=path)
    bag = bag_location(path)
    if bag is None:
        raise DataError("is not a ROS bag (.bag, or a ROS 2 bag directory)", path=path)
    streams: dict[str, _Stream] = {}
    topics: list[dict] = []
    try:
        opened = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        with _as_ros2_if_a_directory(opened, bag) as reader:
            for connection in reader.connections:
                topics.append(
                    {
                        "topic": connection.topic,
                        "type": connection.msgtype,
                        "messages": int(connection.msgcount),
                    }
                )
            read = (*POSE_TYPES, TF_TYPE, POINT_TYPE, JOINT_TYPE)
            checks.check_types(reader.connections, read)
            wanted = [c for c in reader.connections if c.msgtype in read]
            counted: dict[str, int] = {}
            messages = reader.messages(connections=wanted) if wanted else ()  # [] means all
            for connection, received, raw in messages:
                topic, msgtype = connection.topic, connection.msgtype
                counted[topic] = counted.get(topic, 0) + 1
                message = checks.deserialized(reader, raw, topic, msgtype)
                _add(streams, topic, msgtype, message, received)
            miscounted = checks.check_counts(wanted, counted)
    except DataError as exc:
        if exc.path is not None:
            raise
        raise DataError(exc.reason, path=path) from None
    except Exception as exc:  # rosbags' ReaderError, a truncated file's struct/EOF errors...
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise DataError(f"cannot read the ROS bag: {text}", path=path) from None
    if not any(s.kind != JOINT for s in streams.values()):
        listed = ", ".join(f"{t['topic']} ({t['type']})" for t in topics) or "(none)"
        raise DataError(
            "no pose topic (PoseStamped, PoseWithCovarianceStamped, TransformStamped, "
            f"tf2_msgs/TFMessage, PointStamped) in the bag; its topics: {listed}",
            path=path,
        )
    left_out = _tf_outside_the_world(streams)
    frames = sorted({s.frame for s in streams.values() if s.kind != JOINT})
    if len(frames) > 1:
        where = ", ".join(
            f"{name} in {s.frame!r}" for name, s in sorted(streams.items()) if s.kind != JOINT
        )
        raise DataError(
            f"the bodies are posed in {len(frames)} frames ({where}); kinid needs one world "
            "frame: record them in one frame",
            path=path,
        )
    recording = _aligned(streams, path)
    said = checks.notes(recording.meta.pop("done")) + miscounted
    if said:
        recording.meta["bag_checks"] = "; ".join(said)
    used = {s.topic for s in streams.values()}
    for entry in topics:
        entry["read"] = entry["topic"] in used
    recording.meta.update({"topics": topics, "frame": frames[0]})
    if left_out:
        recording.meta["tf_frames_left_out"] = left_out
    return recording


def _tf_outside_the_world(streams: dict[str, _Stream]) -> dict[str, str]:
    """Drop the tf frames posed outside the frame of the pose and point topics (in place).

    A robot's bag carries its whole tf tree (``robot_state_publisher``: each link in its
    parent's frame) beside the instrument's topics; those links are the robot's own model, not
    measurements in the instrument's world. Done only when the pose and point topics share one
    frame. Returns the dropped frames and their parents.
    """
    own = {s.frame for s in streams.values() if s.kind != JOINT and not s.tf}
    if len(own) != 1:
        return {}
    (world,) = own
    dropped = {n: s.frame for n, s in streams.items() if s.tf and s.frame != world}
    for name in dropped:
        del streams[name]
    return dropped


def _add(streams: dict[str, _Stream], topic: str, msgtype: str, message, received: int) -> None:
    if msgtype == JOINT_TYPE:
        names, positions = list(message.name), list(message.position)
        if not positions:
            return  # a driver publishing only velocities or efforts: no reading here
        if len(positions) != len(names):
            raise DataError(
                f"topic {topic}: a JointState message has {len(names)} names and "
                f"{len(positions)} positions"
            )
        for name, position in zip(names, positions, strict=True):
            stream = streams.setdefault(f"joint {name}", _Stream(topic, None, kind=JOINT))
            stream.stamps.append(_stamp(message.header) or received)
            stream.poses.append((float(position),))
        return
    if msgtype == POINT_TYPE:
        stream = streams.setdefault(
            topic, _Stream(topic, message.header.frame_id.lstrip("/"), kind=POINT)
        )
        stream.stamps.append(_stamp(message.header) or received)
        point = message.point
        stream.poses.append((float(point.x), float(point.y), float(point.z)))
        return
    if msgtype == TF_TYPE:
        for transform in message.transforms:
            child = transform.child_frame_id.lstrip("/")
            static = topic.rsplit("/", 1)[-1] == "tf_static"  # /tf_static, /robot/tf_static
            stream = streams.setdefault(
                child, _Stream(topic, transform.header.frame_id.lstrip("/"), static, tf=True)
            )
            parent = transform.header.frame_id.lstrip("/")
            if parent != stream.frame:
                raise DataError(
                    f"topic {topic}: tf frame {child!r} has two parents ({stream.frame!r} and "
                    f"{parent!r})"
                )
            stream.stamps.append(_stamp(transform.header) or received)
            stream.poses.append(
                _pose(transform.transform.translation, transform.transform.rotation)
            )
        return
    if msgtype.endswith("TransformStamped"):
        pose = _pose(message.transform.translation, message.transform.rotation)
    elif msgtype.endswith("PoseWithCovarianceStamped"):
        pose = _pose(message.pose.pose.position, message.pose.pose.orientation)
    else:
        pose = _pose(message.pose.position, message.pose.orientation)
    stream = streams.setdefault(topic, _Stream(topic, message.header.frame_id.lstrip("/")))
    stream.stamps.append(_stamp(message.header) or received)
    stream.poses.append(pose)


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


def _aligned(streams: dict[str, _Stream], path: Path) -> Recording:
    data, done = {}, {}
    for name, s in streams.items():
        stamps, values, done[name] = checks.cleaned(s.stamps, s.poses, s.kind)
        if np.isnan(values).all():
            what = name.removeprefix("joint ") if s.kind == JOINT else f"body {name!r}"
            raise DataError(
                f"topic {s.topic}: {what} has no usable message (every one NaN/inf "
                "or a zero quaternion)",
                path=path,
            )
        data[name] = stamps, values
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
    for name, (stamps, values) in data.items():
        stream = streams[name]
        if name != reference:  # a missing sample: interpolated around, or a gap
            usable = ~np.isnan(values).any(axis=1)
            stamps, values = stamps[usable], values[usable]
        rows = np.full((grid.size, values.shape[1]), np.nan)
        periods = np.diff(stamps)
        median = float(np.median(periods)) if periods.size else 0.0
        stats = {
            "topic": stream.topic,
            "messages": int(stamps.size),
            "rate_hz": round(1e9 / median, 3) if median > 0 else None,
        }
        if stream.static or name == reference:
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
            inside = (grid >= stamps[0]) & (grid <= stamps[-1])
            after = np.searchsorted(stamps, grid[inside], side="left").clip(1, stamps.size - 1)
            exact = stamps[after] == grid[inside]
            before = np.where(exact, after, after - 1)
            span = (stamps[after] - stamps[before]).astype(np.float64)
            gap = span > GAP_PERIODS * median if median > 0 else np.zeros_like(exact)
            t = np.where(span > 0, (grid[inside] - stamps[before]) / np.where(span > 0, span, 1), 0)
            blend = values[before] + t[:, None] * (values[after] - values[before])
            if stream.kind == POSE:
                blend[:, 3:] = _slerp(values[before, 3:], values[after, 3:], t)
            blend[gap] = np.nan
            rows[inside] = blend
            stats.update(
                aligned_frames=int((~gap).sum()),
                gap_frames=int(gap.sum()),
                outside_frames=int((~inside).sum()),
            )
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


def _matrices(rows: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses of (n, 7) rows ``x y z qw qx qy qz`` (NaN rows stay NaN)."""
    out = np.zeros((rows.shape[0], 4, 4))
    out[:, :3, :3] = np_quat_to_matrix(rows[:, 3:])
    out[:, :3, 3] = rows[:, :3]
    out[:, 3, 3] = 1.0
    out[np.isnan(rows).any(axis=1)] = np.nan
    return out
