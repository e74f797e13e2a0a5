"""The values the ``rosbag`` format keeps of a bag's messages, one stream per body or joint.

A message is deserialized, its stamp and values taken, and the message dropped: a stream keeps
one ``int64`` stamp and 7 (a pose: ``x y z qw qx qy qz``), 3 (a point) or 1 (a joint position)
``float64`` values per message, in typed buffers (:class:`array.array`, grown in place) that
become numpy arrays without a copy. A bag's memory is then what is kept (16 to 64 bytes per
kept sample), not its size or its number of messages.
"""

from __future__ import annotations

from array import array
from collections.abc import Sequence

import numpy as np

from kinid.errors import DataError

__all__ = [
    "Stream",
    "add_message",
    "POSE_TYPES",
    "TF_TYPE",
    "POINT_TYPE",
    "JOINT_TYPE",
    "READ_TYPES",
    "POSE",
    "POINT",
    "JOINT",
    "WIDTH",
]

POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
)
"""Message types read as one body per topic."""
TF_TYPE = "tf2_msgs/msg/TFMessage"
POINT_TYPE = "geometry_msgs/msg/PointStamped"
JOINT_TYPE = "sensor_msgs/msg/JointState"
READ_TYPES = (*POSE_TYPES, TF_TYPE, POINT_TYPE, JOINT_TYPE)
"""Every message type read; topics of other types are never read from the storage."""
POSE, POINT, JOINT = "pose", "point", "joint"
"""Kinds of stream: 7 values (x y z qw qx qy qz), 3 (x y z), 1 (a joint position)."""
WIDTH = {POSE: 7, POINT: 3, JOINT: 1}
"""Values per message of each kind of stream."""


class Stream:
    """One body's poses or points, or one joint's readings, as read: stamps (ns) and value rows.

    Attributes:
        topic: The topic the messages came on.
        frame: The frame the body is posed in (``None`` for a joint).
        kind: :data:`POSE`, :data:`POINT` or :data:`JOINT`.
        static: A frame of a ``/tf_static`` topic (it holds at every frame).
        tf: A frame of a ``TFMessage`` topic (``/tf``, ``/tf_static``).
    """

    def __init__(
        self,
        topic: str,
        frame: str | None,
        kind: str = POSE,
        static: bool = False,
        tf: bool = False,
    ) -> None:
        """A stream with no message yet."""
        self.topic, self.frame, self.kind, self.static, self.tf = topic, frame, kind, static, tf
        self._stamps = array("q")  # (n,) ns
        self._values = array("d")  # (n * WIDTH[kind],)

    def __len__(self) -> int:
        """The messages kept."""
        return len(self._stamps)

    def append(self, stamp: int, row: Sequence[float]) -> None:
        """Keep one message's stamp (ns) and its :data:`WIDTH` values."""
        self._stamps.append(stamp)
        self._values.extend(row)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The stamps ``(n,)`` int64 and the rows ``(n, width)`` float64, sharing the buffers.

        The stream keeps no reference to them: what is not used of them is freed with them.
        """
        stamps = np.frombuffer(self._stamps, dtype=np.int64)
        values = np.frombuffer(self._values, dtype=np.float64).reshape(-1, WIDTH[self.kind])
        self._stamps, self._values = array("q"), array("d")
        return stamps, values


def _stamp(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _pose(position, rotation) -> tuple[float, ...]:
    return (
        float(position.x),
        float(position.y),
        float(position.z),
        float(rotation.w),
        float(rotation.x),
        float(rotation.y),
        float(rotation.z),
    )


def add_message(
    streams: dict[str, Stream], topic: str, msgtype: str, message, received: int
) -> None:
    """Keep the values of ``message`` (of ``topic``, received at ``received`` ns) in ``streams``.

    Streams are keyed by body (the topic, or the tf child frame) or by ``"joint NAME"``.

    Raises:
        DataError: A JointState message whose names and positions differ in number, or a tf
            frame with two parents (naming the topic).
    """
    if msgtype == JOINT_TYPE:
        names, positions = list(message.name), list(message.position)
        if not positions:
            return  # a driver publishing only velocities or efforts: no reading here
        if len(positions) != len(names):
            raise DataError(
                f"topic {topic}: a JointState message has {len(names)} names and "
                f"{len(positions)} positions"
            )
        stamp = _stamp(message.header) or received
        for name, position in zip(names, positions, strict=True):
            stream = streams.get(f"joint {name}")
            if stream is None:
                stream = streams[f"joint {name}"] = Stream(topic, None, kind=JOINT)
            stream.append(stamp, (float(position),))
        return
    if msgtype == POINT_TYPE:
        stream = streams.get(topic)
        if stream is None:
            frame = message.header.frame_id.lstrip("/")
            stream = streams[topic] = Stream(topic, frame, kind=POINT)
        point = message.point
        stream.append(
            _stamp(message.header) or received, (float(point.x), float(point.y), float(point.z))
        )
        return
    if msgtype == TF_TYPE:
        for transform in message.transforms:
            child = transform.child_frame_id.lstrip("/")
            parent = transform.header.frame_id.lstrip("/")
            stream = streams.get(child)
            if stream is None:
                static = topic.rsplit("/", 1)[-1] == "tf_static"  # /tf_static, /robot/tf_static
                stream = streams[child] = Stream(topic, parent, static=static, tf=True)
            if parent != stream.frame:
                raise DataError(
                    f"topic {topic}: tf frame {child!r} has two parents ({stream.frame!r} and "
                    f"{parent!r})"
                )
            values = _pose(transform.transform.translation, transform.transform.rotation)
            stream.append(_stamp(transform.header) or received, values)
        return
    if msgtype.endswith("TransformStamped"):
        pose = _pose(message.transform.translation, message.transform.rotation)
    elif msgtype.endswith("PoseWithCovarianceStamped"):
        pose = _pose(message.pose.pose.position, message.pose.pose.orientation)
    else:
        pose = _pose(message.pose.position, message.pose.orientation)
    stream = streams.get(topic)
    if stream is None:
        stream = streams[topic] = Stream(topic, message.header.frame_id.lstrip("/"))
    stream.append(_stamp(message.header) or received, pose)
