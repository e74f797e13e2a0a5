"""A ROS bag's memory is what the reader keeps (frames × bodies), not the bag's size.

Bags are exempt from the input size limit (``tests/test_rosbag.py``), so the reader must not grow
with them: topics kinid does not read are filtered out in the storage (never deserialized), and
the messages read are kept as typed buffers, not Python objects. The slow test writes a bag of
6 million messages with rosbags (5 million on an unread topic, 1 million ``PointStamped`` on a
read one) and reads it in a subprocess that reports its own peak RSS.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import kinid

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from tests.test_rosbag import POINT, POSE, _message  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)
TEXT = "std_msgs/msg/String"
READ, UNREAD = 1_000_000, 5_000_000
"""Messages on the read topic (``/tracker``, PointStamped) and on the unread one (``/chatter``)."""
CEILING_MIB = 200
"""The reader's peak RSS above the process's before reading (measured: 107 MiB; 340 before the
reader kept typed buffers instead of lists of tuples; docs/reliability.md)."""

CHILD = """
import json, sys
from pathlib import Path

import rosbags.highlevel, rosbags.rosbag2, rosbags.typesys
import kinid
from kinid.recording.formats.rosbag import read_rosbag

deserialized = []
plain = rosbags.highlevel.AnyReader.deserialize
def counting(self, raw, msgtype):
    deserialized.append(msgtype)
    return plain(self, raw, msgtype)
rosbags.highlevel.AnyReader.deserialize = counting

read_rosbag(Path(sys.argv[2]))  # a small bag first: the modules the reader imports are loaded
deserialized.clear()
status = Path("/proc/self/status").read_text()
before_kib = int(status.split("VmRSS:")[1].split()[0])
recording = read_rosbag(Path(sys.argv[1]))
print(json.dumps({
    "before_kib": before_kib,
    # VmHWM, this process's own peak: ru_maxrss would carry the parent's (pytest's, with torch)
    # across fork and exec
    "peak_kib": int(Path("/proc/self/status").read_text().split("VmHWM:")[1].split()[0]),
    "frames": recording.n_frames,
    "points": sorted(recording.points),
    "deserialized": sorted(set(deserialized)),
    "n_deserialized": len(deserialized),
    "topics": recording.meta["topics"],
    "checks": recording.meta.get("bag_checks"),
}))
"""


def _big_bag(path: Path, read: int = READ) -> Path:
    """``read`` PointStamped messages at 100 Hz, each followed by UNREAD / READ Strings.

    One serialized message per topic is written again and again (rosbags' writer, sqlite3
    storage): the points' header stamps are zero, so the reader stamps them with their distinct
    receive times, as it does a publisher's unset stamps.
    """
    types = STORE.types
    stamp = types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="world")
    where = types["geometry_msgs/msg/Point"](x=0.5, y=-0.25, z=1.0)
    point = STORE.serialize_cdr(types[POINT](header=header, point=where), POINT)
    text = STORE.serialize_cdr(types[TEXT](data="x"), TEXT)
    per = UNREAD // READ
    with Writer(path, version=8) as writer:
        tracker = writer.add_connection("/tracker", POINT, typestore=STORE)
        chatter = writer.add_connection("/chatter", TEXT, typestore=STORE)
        write = writer.write
        for k in range(read):
            ns = 1_000_000 + k * 10_000_000
            write(tracker, ns, point)
            for j in range(per):
                write(chatter, ns + 1 + j, text)
    return path


@pytest.mark.slow
def test_a_bag_of_six_million_messages_is_read_within_the_memory_ceiling(tmp_path: Path) -> None:
    """About 40 s to write the bag, 10-20 s to read it (2 cores); 300 MB of disk."""
    bag, small = _big_bag(tmp_path / "big"), _big_bag(tmp_path / "small", read=100)
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(bag), str(small)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.splitlines()[-1])
    assert result["frames"] == READ and result["points"] == ["/tracker"]
    assert result["checks"] is None  # every message listed was read, none dropped
    assert result["deserialized"] == [POINT] and result["n_deserialized"] == READ
    listed = {t["topic"]: (t["messages"], t["read"]) for t in result["topics"]}
    assert listed == {"/tracker": (READ, True), "/chatter": (UNREAD, False)}
    grown_mib = (result["peak_kib"] - result["before_kib"]) / 1024
    assert grown_mib < CEILING_MIB, f"the reader grew by {grown_mib:.0f} MiB"


def test_an_unread_topic_is_never_deserialized(tmp_path: Path) -> None:
    """Messages of a type kinid does not read are not even parsed: garbage there is harmless."""
    fields = {"xyz": (0.1, 0, 0), "angle": 0.0, "frame": "world", "child": None}
    with Writer(tmp_path / "mixed", version=8) as writer:
        flange = writer.add_connection("/flange", POSE, typestore=STORE)
        chatter = writer.add_connection("/chatter", TEXT, typestore=STORE)
        for k in range(10):
            pose = STORE.serialize_cdr(_message(STORE, POSE, k / 10, fields), POSE)
            writer.write(flange, k * 10**8, pose)
            writer.write(chatter, k * 10**8 + 1, b"\xff" * 7)  # no String deserializes from it
    recording = kinid.read_recording(tmp_path / "mixed")
    assert recording.n_frames == 10
    listed = {t["topic"]: t["read"] for t in recording.meta["topics"]}
    assert listed == {"/flange": True, "/chatter": False}


def test_a_ros1_bag_indexes_only_the_topics_read(tmp_path: Path) -> None:
    """rosbags indexes every message of a ROS 1 bag when it opens it (about 170 bytes each); the
    reader's index holds the read topics only, and the others keep their counts."""
    from kinid.recording.formats.rosbag_open import opened
    from kinid.recording.formats.rosbag_streams import READ_TYPES

    store = get_typestore(Stores.ROS1_NOETIC)
    fields = {"xyz": (0.1, 0, 0), "angle": 0.0, "frame": "world", "child": None}
    path = tmp_path / "take.bag"
    with Writer1(path) as writer:
        flange = writer.add_connection("/flange", POSE, typestore=store)
        chatter = writer.add_connection("/chatter", TEXT, typestore=store)
        text = store.serialize_ros1(store.types[TEXT](data="x"), TEXT)
        for k in range(10):
            pose = store.serialize_ros1(_message(store, POSE, 1 + k / 10, fields), POSE)
            writer.write(flange, 10**9 + k * 10**8, pose)
            for j in range(3):
                writer.write(chatter, 10**9 + k * 10**8 + 1 + j, text)
    with opened(path, READ_TYPES) as reader:
        (bag,) = reader.readers
        index = {c.topic: len(bag.indexes[c.id]) for c in bag.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert index == {"/flange": 10, "/chatter": 0}
    assert counts == {"/flange": 10, "/chatter": 30}
    recording = kinid.read_recording(path)
    assert recording.n_frames == 10
    listed = {t["topic"]: (t["messages"], t["read"]) for t in recording.meta["topics"]}
    assert listed == {"/flange": (10, True), "/chatter": (30, False)}
