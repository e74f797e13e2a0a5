"""Hostile or broken ROS bags: one error line naming the topic and the bag, or read as they are
with what was done said in ``meta["bag_checks"]`` (one line in ``kinid data``)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import DataError

pytest.importorskip("rosbags")

from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from tests.test_rosbag import JOINTS, POINT, POSE, Bag, _message  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)
ROBOT = str(Path(__file__).parents[1] / "models" / "knee_1dof.urdf")


def _error(path: Path) -> str:
    with pytest.raises(DataError) as info:
        kinid.read_recording(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    return message


def _flange(path: Path, storage: str = "sqlite3", n: int = 50) -> Path:
    bag = Bag()
    for k in range(n):
        bag.pose("/flange", POSE, k / 10, (k / 10, 0, 0))
    return bag.write(path, storage)


def _storage(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))


def _raw(path: Path, entries) -> Path:
    """A ROS 2 bag of (topic, type, header stamp s, receive s, xyz or raw bytes) entries."""
    with Writer2(path, version=8) as writer:
        connections = {}
        for topic, msgtype, stamp, received, xyz in entries:
            key = (topic, msgtype)
            if key not in connections:
                connections[key] = writer.add_connection(topic, msgtype, typestore=STORE)
            fields = {"xyz": xyz, "angle": 0.0, "frame": "world", "child": None}
            data = (
                xyz
                if isinstance(xyz, bytes)
                else STORE.serialize_cdr(_message(STORE, msgtype, stamp, fields), msgtype)
            )
            writer.write(connections[key], int(round(received * 1e9)), data)
    return path


def _data_line(path: Path) -> str:
    """The ``bag_checks`` line ``kinid data`` prints."""
    result = CliRunner().invoke(cli, ["data", str(path)])
    assert result.exit_code == 0, result.output
    (line,) = [line for line in result.output.splitlines() if "bag_checks" in line]
    return line


def test_a_truncated_sqlite3_storage(tmp_path: Path) -> None:
    path = _flange(tmp_path / "cut")
    db = _storage(path)
    db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])
    assert "cannot read the ROS bag" in _error(path)


def _mcap_chunk(data: bytearray) -> tuple[int, int]:
    """Offset and length of the first chunk record (opcode 0x06) of an MCAP file."""
    at = 8  # past the magic
    while data[at] != 0x06:
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    return at, struct.unpack_from("<Q", data, at + 1)[0]


def test_an_mcap_with_a_bad_crc_or_a_corrupt_chunk(tmp_path: Path) -> None:
    path = _flange(tmp_path / "crc", "mcap")
    data = bytearray(_storage(path).read_bytes())
    at, _ = _mcap_chunk(data)
    crc = struct.unpack_from("<I", data, at + 9 + 24)[0]  # the chunk's uncompressed CRC
    struct.pack_into("<I", data, at + 9 + 24, crc ^ 0xDEADBEEF)
    _storage(path).write_bytes(data)
    assert "cannot read the ROS bag: Chunk checksum mismatch" in _error(path)
    path = _flange(tmp_path / "chunk", "mcap")
    data = bytearray(_storage(path).read_bytes())
    at, length = _mcap_chunk(data)
    for k in range(at + 9 + 60, at + 9 + length, 13):  # its records, garbled
        data[k] ^= 0xFF
    _storage(path).write_bytes(data)
    assert "topic /flange: the bag lists 50 messages and none could be read" in _error(path)


def test_a_cdr_payload_that_does_not_deserialize(tmp_path: Path) -> None:
    entries = [("/flange", POSE, k / 10, k / 10, (0, 0, 0)) for k in range(5)]
    entries.append(("/flange", POSE, 0.5, 0.5, b"\x00\x01\x00\x00garbage"))
    message = _error(_raw(tmp_path / "cdr", entries))
    assert "topic /flange: a geometry_msgs/msg/PoseStamped message does not deserialize" in message


def test_nan_and_inf_values_are_missing_samples(tmp_path: Path) -> None:
    """A driver's NaN for an unhomed joint, a tracker's inf when it loses the reflector: missing
    samples of their topic (the reference's frame is missing; others are interpolated around
    them, never across a gap); a joint that is never homed is an error naming its topic."""
    nan, inf = float("nan"), float("inf")
    bag = Bag()
    for k in range(20):
        t = k / 10
        bag.pose("/flange", POSE, t, (nan if k == 3 else t, 0, 0))
        bag.pose("/tool", POSE, t + 0.01, (t, inf if k == 6 else 0, 0))
        bag.pose("/tracker", POINT, t + 0.02, (inf if k == 5 else t, 0, 0))
        bag.pose("/joint_states", JOINTS, t + 0.03, (nan if k in (4, 9) else t, 0, 0))
    path = bag.write(tmp_path / "nan", "mcap")
    recording = kinid.read_recording(path)
    assert recording.n_frames == 20
    flange = recording.poses["/flange"][:, 0, 3]
    assert np.isnan(flange).tolist() == [k == 3 for k in range(20)]
    times = np.arange(20) / 10
    np.testing.assert_allclose(recording.poses["/tool"][1:, 0, 3], times[1:] - 0.01, atol=1e-9)
    np.testing.assert_allclose(recording.points["/tracker"][1:, 0], times[1:] - 0.02, atol=1e-9)
    np.testing.assert_allclose(recording.joints["j1"][1:], times[1:] - 0.03, atol=1e-9)
    assert recording.joint_streams["j1"].values.size == 18  # as streamed, without the NaNs
    said = recording.meta["bag_checks"]
    for part in ("/flange: 1 NaN/inf", "/tool: 1 NaN/inf", "/tracker: 1", "joint j1: 2 NaN/inf"):
        assert part in said
    assert "joint j1: 2 NaN/inf samples (missing)" in _data_line(path)
    never = Bag()
    for k in range(5):
        never.pose("/flange", POSE, k / 10, (0, 0, 0))
        never.pose("/joint_states", JOINTS, k / 10, (nan, 0, 0))
    message = _error(never.write(tmp_path / "never", "sqlite3"))
    assert "topic /joint_states: j1 has no usable message" in message


def test_a_zero_quaternion_is_a_missing_sample(tmp_path: Path) -> None:
    store = STORE
    path = tmp_path / "zero"
    with Writer2(path, version=8) as writer:
        flange = writer.add_connection("/flange", POSE, typestore=store)
        tool = writer.add_connection("/tool", POSE, typestore=store)
        for k in range(10):
            fields = {"xyz": (k / 10, 0, 0), "angle": 0.0, "frame": "world", "child": None}
            for connection, dt in ((flange, 0.0), (tool, 0.01)):
                message = _message(store, POSE, k / 10 + dt, fields)
                if k == 4:
                    message.pose.orientation.w = 0.0
                writer.write(connection, k * 10**8, store.serialize_cdr(message, POSE))
    recording = kinid.read_recording(path)
    assert np.isnan(recording.poses["/flange"][:, 0, 0]).tolist() == [k == 4 for k in range(10)]
    assert not np.isnan(recording.poses["/tool"][1:, 0, 0]).any()  # interpolated around it
    assert "/tool: 1 zero quaternions (missing)" in recording.meta["bag_checks"]
    assert "/flange: 1 zero quaternions (missing)" in _data_line(path)


def test_stamps_going_backwards_are_sorted(tmp_path: Path) -> None:
    stamps = [0.0, 0.1, 0.2, 0.15, 0.3, 0.4, 0.35, 0.5]  # header stamps; received in order
    entries = [("/flange", POSE, s, k / 10, (s, 0, 0)) for k, s in enumerate(stamps)]
    path = _raw(tmp_path / "backwards", entries)
    recording = kinid.read_recording(path)
    np.testing.assert_allclose(recording.time, sorted(stamps), atol=1e-9)
    np.testing.assert_allclose(recording.poses["/flange"][:, 0, 3], sorted(stamps), atol=1e-9)
    assert recording.meta["bag_checks"] == "/flange: 2 stamps going backwards (sorted)"
    assert _data_line(path) == "  bag_checks: /flange: 2 stamps going backwards (sorted)"


def test_duplicate_stamps_are_dropped(tmp_path: Path) -> None:
    bag = Bag()
    for k in range(10):
        bag.pose("/flange", POSE, k / 10, (k / 10, 0, 0))
        if k in (2, 7):
            bag.pose("/flange", POSE, k / 10, (9.0, 0, 0))  # the same stamp again
    path = bag.write(tmp_path / "twice", "sqlite3")
    recording = kinid.read_recording(path)
    assert recording.n_frames == 10
    np.testing.assert_allclose(recording.poses["/flange"][:, 0, 3], np.arange(10) / 10)
    assert _data_line(path) == "  bag_checks: /flange: 2 duplicate stamps (dropped)"


def test_a_topic_whose_type_changes(tmp_path: Path) -> None:
    entries = []
    for k in range(5):
        entries.append(("/flange", POSE, k / 10, k / 10, (0, 0, 0)))
        entries.append(("/flange", POINT, k / 10 + 0.05, k / 10 + 0.05, (0, 0, 0)))
    message = _error(_raw(tmp_path / "types", entries))
    assert (
        "topic /flange: its type changes (geometry_msgs/msg/PointStamped, "
        "geometry_msgs/msg/PoseStamped)" in message
    )


def test_a_metadata_yaml_that_lies_about_message_counts(tmp_path: Path) -> None:
    path = _flange(tmp_path / "lies")
    yaml = path / "metadata.yaml"
    yaml.write_text(yaml.read_text().replace("message_count: 50", "message_count: 500"))
    recording = kinid.read_recording(path)
    assert recording.n_frames == 50  # the messages in the storage are the ones used
    assert _data_line(path) == "  bag_checks: /flange lists 500 messages, 50 read"


def test_a_bag_directory_with_no_storage_file(tmp_path: Path) -> None:
    path = _flange(tmp_path / "empty")
    _storage(path).unlink()
    message = _error(path)
    assert "cannot read the ROS bag" in message and "empty.db3" in message


def test_identify_on_a_hostile_bag_prints_one_error_line_and_writes_nothing(tmp_path) -> None:
    entries = [("/flange", POSE, k / 10, k / 10, (0, 0, 0)) for k in range(5)]
    entries.append(("/flange", POSE, 0.5, 0.5, b"garbage"))
    path = _raw(tmp_path / "cdr", entries)
    out = tmp_path / "run"
    args = ["identify", "--robot", ROBOT, "--data", str(path), "--out", str(out), "--epochs", "2"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code != 0
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    assert "topic /flange" in lines[0] and not out.exists()
