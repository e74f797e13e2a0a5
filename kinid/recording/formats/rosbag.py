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

Memory: only the topics of the types above are read from the storage (rosbags' connection
filter: an SQL ``WHERE`` on sqlite3, MCAP chunks without them skipped, the others' messages
never deserialized); each message read is deserialized, its stamp and values kept in typed
buffers (:mod:`.rosbag_streams`, 16 to 64 bytes per sample) and dropped. Memory is thus bounded
by what is kept (frames × bodies), not by the bag's size; a ROS 1 ``.bag`` adds its index, which
holds the messages of the read types only (:mod:`.rosbag_open`, about 170 bytes each).
"""

from __future__ import annotations

from pathlib import Path

from kinid.errors import DataError
from kinid.recording.formats import rosbag_checks as checks
from kinid.recording.formats.rosbag_align import GAP_PERIODS, aligned
from kinid.recording.formats.rosbag_open import bag_location, opened
from kinid.recording.formats.rosbag_streams import (
    JOINT,
    POSE_TYPES,
    READ_TYPES,
    Stream,
    add_message,
)
from kinid.recording.recording import Recording

__all__ = ["read_rosbag", "bag_location", "GAP_PERIODS", "POSE_TYPES"]


def read_rosbag(path: Path, *, units: str | None = None) -> Recording:
    """Read the pose topics and tf frames of a ROS bag (see the module docstring).

    Raises:
        DataError: rosbags is not installed, the bag cannot be read, it has no pose topic, its
            bodies are posed in several frames, or a body does not overlap the reference in time.
    """
    try:
        import rosbags.highlevel  # noqa: F401
    except ImportError:
        raise DataError(
            "reading ROS bags needs the rosbags package: pip install 'kinid[ros]'", path=path
        ) from None
    if units is not None and units != "m":
        raise DataError(f"ROS bags are in metres; --units {units} does not apply", path=path)
    bag = bag_location(path)
    if bag is None:
        raise DataError("is not a ROS bag (.bag, or a ROS 2 bag directory)", path=path)
    streams: dict[str, Stream] = {}
    topics: list[dict] = []
    try:
        with opened(bag, READ_TYPES) as reader:
            for connection in reader.connections:
                topics.append(
                    {
                        "topic": connection.topic,
                        "type": connection.msgtype,
                        "messages": int(connection.msgcount),
                    }
                )
            checks.check_types(reader.connections, READ_TYPES)
            wanted = [c for c in reader.connections if c.msgtype in READ_TYPES]
            counted: dict[str, int] = {}
            messages = reader.messages(connections=wanted) if wanted else ()  # [] means all
            for connection, received, raw in messages:
                topic, msgtype = connection.topic, connection.msgtype
                counted[topic] = counted.get(topic, 0) + 1
                message = checks.deserialized(reader, raw, topic, msgtype)
                add_message(streams, topic, msgtype, message, received)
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
    recording = aligned(streams, path)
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


def _tf_outside_the_world(streams: dict[str, Stream]) -> dict[str, str]:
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
