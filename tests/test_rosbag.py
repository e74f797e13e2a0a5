"""ROS bags in: each pose message type, ROS 1 and ROS 2 storages, time alignment, bad bags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import DataError

rosbags = pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

POSE = "geometry_msgs/msg/PoseStamped"
COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM = "geometry_msgs/msg/TransformStamped"
TF = "tf2_msgs/msg/TFMessage"
JOINTS = "sensor_msgs/msg/JointState"
POINT = "geometry_msgs/msg/PointStamped"


class Bag:
    """Messages to write, as (topic, type, stamp in s, fields), into any of the storages."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, str, float, dict]] = []

    def pose(self, topic, msgtype, t, xyz, angle=0.0, frame="world", child=None):
        self.messages.append(
            (topic, msgtype, t, {"xyz": xyz, "angle": angle, "frame": frame, "child": child})
        )

    def write(self, path: Path, storage: str) -> Path:
        store = get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE)
        if storage == "ros1":
            writer = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer = Writer2(path, version=8, storage_plugin=plugin)
        with writer:
            connections = {}
            for topic, msgtype, t, fields in sorted(self.messages, key=lambda m: m[2]):
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
                message = _message(store, msgtype, t, fields)
                data = (
                    store.serialize_ros1(message, msgtype)
                    if storage == "ros1"
                    else store.serialize_cdr(message, msgtype)
                )
                writer.write(connections[topic], int(round(t * 1e9)), data)
        return path


def _message(store, msgtype: str, t: float, fields: dict):
    types = store.types
    if msgtype == "std_msgs/msg/String":
        return types[msgtype](data="not a pose")
    stamp = types["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round((t % 1) * 1e9)))
    header_fields = types["std_msgs/msg/Header"].__dataclass_fields__
    extra = {"seq": 0} if "seq" in header_fields else {}
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id=fields["frame"], **extra)
    if msgtype == JOINTS:  # xyz: the positions (as many as names, unless testing a bad one)
        names = fields.get("child") or ["j1"]
        positions = [float(v) for v in fields["xyz"]]
        return types[JOINTS](
            header=header,
            name=list(names),
            position=np.array(positions if len(positions) > 3 else positions[: len(names)]),
            velocity=np.array([]),
            effort=np.array([]),
        )
    x, y, z = (float(v) for v in fields["xyz"])
    half = fields["angle"] / 2
    quat = types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))
    if msgtype == POINT:
        return types[POINT](header=header, point=types["geometry_msgs/msg/Point"](x=x, y=y, z=z))
    if msgtype in (TRANSFORM, TF):
        transform = types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z), rotation=quat
        )
        stamped = types[TRANSFORM](
            header=header, child_frame_id=fields["child"] or "child", transform=transform
        )
        return stamped if msgtype == TRANSFORM else types[TF](transforms=[stamped])
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z), orientation=quat
    )
    if msgtype == COVARIANCE:
        with_covariance = types["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose, covariance=np.zeros(36)
        )
        return types[COVARIANCE](header=header, pose=with_covariance)
    return types[POSE](header=header, pose=pose)


def signal(t: float) -> tuple[tuple[float, float, float], float]:
    """A known motion: position linear in time, rotation about z at a constant rate."""
    return (0.1 + 0.2 * t, -0.05 * t, 0.3), 0.5 * t


@pytest.mark.parametrize("storage", ["ros1", "sqlite3", "mcap"])
@pytest.mark.parametrize("msgtype", [POSE, COVARIANCE, TRANSFORM])
def test_each_pose_type_in_each_storage(tmp_path: Path, storage: str, msgtype: str) -> None:
    bag = Bag()
    for k in range(20):
        t = 100.0 + k / 50
        xyz, angle = signal(t)
        bag.pose("/flange", msgtype, t, xyz, angle)
    bag.pose("/joint_states", JOINTS, 100.0, (0.3, 0, 0))
    name = "take.bag" if storage == "ros1" else "take"
    path = bag.write(tmp_path / name, storage)
    recording = kinid.read_recording(path)
    assert recording.bodies == ["/flange"] and recording.n_frames == 20
    assert recording.meta["format"] == "rosbag"
    np.testing.assert_allclose(recording.time, np.arange(20) / 50, atol=1e-9)
    xyz, angle = signal(100.0 + 7 / 50)
    pose = recording.poses["/flange"][7]
    np.testing.assert_allclose(pose[:3, 3], xyz, atol=1e-12)
    np.testing.assert_allclose(
        pose[:2, :2],
        [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]],
        atol=1e-12,
    )
    read = {t["topic"]: t["read"] for t in recording.meta["topics"]}
    assert read == {"/flange": True, "/joint_states": True}
    assert recording.joints["j1"][0] == 0.3 and np.isnan(recording.joints["j1"][1:]).all()
    if storage != "ros1":  # the .db3 / .mcap file inside the bag directory works too
        inner = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
        assert kinid.read_recording(inner).n_frames == 20


def test_tf_frames_and_static_frames(tmp_path: Path) -> None:
    bag = Bag()
    for k in range(30):
        t = k / 30
        xyz, angle = signal(t)
        bag.pose("/tf", TF, t, xyz, angle, frame="world", child="flange")
    bag.pose("/tf_static", TF, 0.0, (1.0, 2.0, 3.0), frame="world", child="base")
    recording = kinid.read_recording(
        bag.write(tmp_path / "tf", "sqlite3"), mapping={"flange": "tool"}
    )
    assert sorted(recording.bodies) == ["base", "tool"]
    np.testing.assert_allclose(recording.poses["base"][:, :3, 3], np.tile([1.0, 2.0, 3.0], (30, 1)))
    assert recording.meta["alignment"]["base"]["rate_hz"] is None  # static


def test_streams_at_other_rates_are_interpolated_onto_the_reference(tmp_path: Path) -> None:
    """A 30 Hz body on a 100 Hz reference: linear positions and slerp rotations are exact."""
    bag = Bag()
    for k in range(201):
        t = k / 100
        bag.pose("/reference", POSE, t, (0.0, 0.0, 0.0))
    for k in range(61):
        t = 0.005 + k / 30
        if 0.9 < t < 1.2:  # a 0.3 s dropout: longer than 3 periods
            continue
        xyz, angle = signal(t)
        bag.pose("/slow", POSE, t, xyz, angle)
    recording = kinid.read_recording(bag.write(tmp_path / "rates", "mcap"))
    assert recording.n_frames == 201
    slow = recording.poses["/slow"]
    stats = recording.meta["alignment"]["/slow"]
    assert stats["outside_frames"] == 1  # t = 0 is before the first message
    assert stats["gap_frames"] > 20 and stats["messages"] == 52
    present = ~np.isnan(slow[:, 0, 0])
    assert present.sum() == stats["aligned_frames"]
    for k in np.flatnonzero(present):
        xyz, angle = signal(k / 100)
        np.testing.assert_allclose(slow[k, :3, 3], xyz, atol=1e-9)
        np.testing.assert_allclose(slow[k, 1, 0], math.sin(angle), atol=1e-9)
    gap = (np.arange(201) / 100 > 0.94) & (np.arange(201) / 100 < 1.16)
    assert np.isnan(slow[gap, 0, 0]).all()  # never across the dropout


def test_kinid_data_lists_the_topics(tmp_path: Path) -> None:
    bag = Bag()
    for k in range(10):
        bag.pose("/flange", POSE, k / 10, (k / 10, 0, 0))
    bag.pose("/joint_states", JOINTS, 0.0, (0.3, 0, 0))
    bag.pose("/odom", "geometry_msgs/msg/PointStamped", 0.0, (0.3, 0, 0))
    bag.messages.append(("/odd", "std_msgs/msg/String", 0.0, {}))
    result = CliRunner().invoke(cli, ["data", str(bag.write(tmp_path / "take.bag", "ros1"))])
    assert result.exit_code == 0, result.output
    assert "/joint_states  sensor_msgs/msg/JointState  1 messages  read" in result.output
    assert "/odd  std_msgs/msg/String  1 messages  not read" in result.output
    assert "/flange: 10 messages, 10 Hz; 10 frames aligned" in result.output


@pytest.mark.parametrize("storage", ["ros1", "mcap"])
def test_joint_states_and_points_are_aligned_on_the_pose_stream(tmp_path: Path, storage) -> None:
    """JointState at 30 Hz and a laser tracker's PointStamped at 20 Hz on a 100 Hz pose stream:
    linear in time, so the interpolated readings and points are exact; a long gap stays
    missing."""
    bag = Bag()
    for k in range(101):
        bag.pose("/base", POSE, k / 100, (0.0, 0.0, 0.0))
    for k in range(31):
        t = 0.002 + k / 30
        if 0.4 < t < 0.6:
            continue  # a dropout of the encoders
        bag.pose("/joint_states", JOINTS, t, (0.5 * t, -t, 0.0), child=["shoulder", "elbow"])
    for k in range(21):
        t = 0.001 + k / 20
        bag.pose("/tracker/point", POINT, t, (t, 2 * t, 0.3), frame="world")
    recording = kinid.read_recording(
        bag.write(tmp_path / ("take.bag" if storage == "ros1" else "take"), storage),
        mapping={"/tracker/point": "flange", "elbow": "joint3"},
    )
    assert recording.bodies == ["/base", "flange"] and list(recording.points) == ["flange"]
    assert sorted(recording.joints) == ["joint3", "shoulder"]
    times = np.arange(101) / 100
    shoulder, elbow = recording.joints["shoulder"], recording.joints["joint3"]
    read = ~np.isnan(shoulder)
    np.testing.assert_allclose(shoulder[read], 0.5 * times[read], atol=1e-9)
    np.testing.assert_allclose(elbow[read], -times[read], atol=1e-9)
    assert np.isnan(shoulder[(times > 0.44) & (times < 0.56)]).all()  # never across the gap
    assert np.isnan(shoulder[0])  # before the first reading
    points = recording.points["flange"]
    there = ~np.isnan(points[:, 0])
    np.testing.assert_allclose(points[there], np.c_[times, 2 * times, np.full(101, 0.3)][there])
    stats = recording.meta["alignment"]
    assert stats["joint:shoulder"]["gap_frames"] > 5 and stats["/tracker/point"]["messages"] == 21


def test_a_bag_of_points_alone_is_aligned_on_the_points(tmp_path: Path) -> None:
    bag = Bag()
    for k in range(10):
        bag.pose("/point", POINT, k / 10, (k / 10, 0.0, 0.0))
        bag.pose("/joint_states", JOINTS, k / 10 + 0.01, (k / 10, 0.0, 0.0))
    recording = kinid.read_recording(bag.write(tmp_path / "points.bag", "ros1"))
    assert recording.bodies == ["/point"] and recording.n_frames == 10
    np.testing.assert_allclose(recording.joints["j1"][1:], np.arange(1, 10) / 10 - 0.01)


def test_a_robots_own_tf_tree_beside_the_instruments_topics_is_left_out(tmp_path) -> None:
    """A calibration bag recorded with everything: the robot's tf links (each in its parent's
    frame) do not clash with the laser tracker's frame; a JointState without positions (a
    gripper driver's efforts) gives no reading and no error."""
    bag = Bag()
    for k in range(20):
        t = k / 10
        bag.pose("/tracker/point", POINT, t, (t, 0, 0), frame="tracker_world")
        bag.pose("/joint_states", JOINTS, t + 0.01, (t, 0.5 * t), child=["j1", "j2"])
        bag.pose("/tf", TF, t + 0.01, (0, 0, 0.1), angle=t, frame="base_link", child="link1")
        bag.pose("/tf", TF, t + 0.02, (0.3, 0, 0), angle=t, frame="link1", child="link2")
        bag.pose("/gripper/joint_states", JOINTS, t, (), child=["finger"])
    recording = kinid.read_recording(bag.write(tmp_path / "all", "mcap"))
    assert recording.bodies == ["/tracker/point"] and sorted(recording.joints) == ["j1", "j2"]
    assert recording.meta["tf_frames_left_out"] == {"link1": "base_link", "link2": "link1"}
    shown = CliRunner().invoke(cli, ["data", str(tmp_path / "all")])
    assert shown.exit_code == 0, shown.output
    assert (
        "  tf frames left out (not posed in the bodies' frame: the robot's own tree): link1 "
        "(in base_link), link2 (in link1)" in shown.output.splitlines()
    )


def _error(path: Path, **kwargs) -> str:
    with pytest.raises(DataError) as info:
        kinid.read_recording(path, **kwargs)
    return str(info.value)


def test_bad_bags_fail_in_one_line_naming_the_topic(tmp_path: Path) -> None:
    joints = Bag()
    joints.pose("/joint_states", JOINTS, 0.0, (0.3, 0, 0))
    message = _error(joints.write(tmp_path / "joints.bag", "ros1"))
    assert "no pose topic" in message and "/joint_states (sensor_msgs/msg/JointState)" in message
    uneven = Bag()
    uneven.pose("/a", POSE, 0.0, (0, 0, 0))
    uneven.pose("/joint_states", JOINTS, 0.0, (1, 2, 3, 4), child=["j1", "j2", "j3"])
    message = _error(uneven.write(tmp_path / "uneven.bag", "ros1"))
    assert "topic /joint_states: a JointState message has 3 names and 4 positions" in message
    late = Bag()
    for k in range(5):
        late.pose("/a", POSE, k / 10, (0, 0, 0))
        late.pose("/joint_states", JOINTS, 10 + k / 10, (0.1, 0, 0))
    assert "topic /joint_states: joint j1 has no message" in _error(
        late.write(tmp_path / "late.bag", "ros1")
    )
    apart = Bag()
    for k in range(5):
        apart.pose("/a", POSE, k / 10, (0, 0, 0))
        apart.pose("/a", POSE, 0.05 + k / 10, (0, 0, 0))
        apart.pose("/b", POSE, 10 + k / 10, (0, 0, 0))
    assert "topic /b" in _error(apart.write(tmp_path / "apart.bag", "ros1"))
    overlapping = Bag()
    for k in range(5):
        overlapping.pose("/a", POSE, k / 10, (0, 0, 0))
    overlapping.write(tmp_path / "one.bag", "ros1")
    frames = Bag()
    frames.pose("/a", POSE, 0.0, (0, 0, 0), frame="world")
    frames.pose("/b", POSE, 0.0, (0, 0, 0), frame="camera")
    assert "posed in 2 frames" in _error(frames.write(tmp_path / "frames.bag", "ros1"))
    good = Bag()
    for k in range(50):
        good.pose("/a", POSE, k / 10, (0, 0, 0))
    path = good.write(tmp_path / "cut.bag", "ros1")
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert "cannot read the ROS bag" in _error(path)
    with pytest.raises(DataError, match=r"--map names body '/nope'"):
        kinid.read_recording(tmp_path / "one.bag", mapping={"/nope": "x"})
    assert "are in metres" in _error(tmp_path / "frames.bag", units="mm")


def test_map_renames_bag_topics_to_model_bodies(tmp_path: Path) -> None:
    """A simulated knee's bodies as /mocap/<body> topics: --map gives the model's names back."""
    model = kinid.load_robot(Path(__file__).parents[1] / "models" / "knee_1dof.urdf")
    recording, _truth, _ = kinid.simulate(model, 200, seed=3)
    bag = Bag()
    for body, poses in recording.poses.items():
        for k, pose in enumerate(poses):
            bag.pose(f"/mocap/{body}", POSE, 5.0 + float(recording.time[k]), pose[:3, 3])
    path = bag.write(tmp_path / "knee", "sqlite3")
    mapping = {f"/mocap/{b}": b for b in recording.poses}
    read = kinid.read_recording(path, mapping=mapping)
    assert sorted(read.bodies) == sorted(recording.poses)
    for body in recording.poses:
        np.testing.assert_allclose(
            read.poses[body][:, :3, 3], recording.poses[body][:, :3, 3], atol=1e-9
        )


def test_unset_stamps_and_quaternions(tmp_path: Path) -> None:
    """header.stamp left zero: the bag's time is used; a zero quaternion is a missing frame."""
    bag = Bag()
    for k in range(10):
        bag.pose("/flange", POSE, k / 10, (k / 10, 0, 0))
    path = bag.write(tmp_path / "stamps.bag", "ros1")
    store = get_typestore(Stores.ROS1_NOETIC)
    unset = tmp_path / "unset.bag"
    with Writer1(unset) as writer:
        connection = writer.add_connection("/flange", POSE, typestore=store)
        for k in range(10):
            message = _message(
                store,
                POSE,
                0.0,
                {"xyz": (k / 10, 0, 0), "angle": 0.0, "frame": "world", "child": None},
            )
            if k == 4:
                message.pose.orientation.w = 0.0
            writer.write(connection, int(1e9 + k * 1e8), store.serialize_ros1(message, POSE))
    recording = kinid.read_recording(unset)
    assert recording.n_frames == 10  # stamps from the bag, not one frame at t = 0
    np.testing.assert_allclose(recording.time, np.arange(10) / 10, atol=1e-9)
    missing = np.isnan(recording.poses["/flange"][:, 0, 0])
    assert missing.tolist() == [k == 4 for k in range(10)]
    assert kinid.read_recording(path).n_frames == 10


def test_a_bag_is_not_refused_by_its_size(tmp_path: Path, monkeypatch) -> None:
    """Bags are read message by message: the limit on recordings does not apply to them."""
    bag = Bag()
    for k in range(10):
        bag.pose("/flange", POSE, k / 10, (k / 10, 0, 0))
    path = bag.write(tmp_path / "take.bag", "ros1")
    monkeypatch.setenv("KINID_MAX_INPUT_MB", str(path.stat().st_size / 2**21))  # half its size
    assert kinid.read_recording(path).n_frames == 10
    npz = tmp_path / "take.npz"
    kinid.write_recording(kinid.read_recording(path), npz)
    monkeypatch.setenv("KINID_MAX_INPUT_MB", str(npz.stat().st_size / 2**21))
    with pytest.raises(DataError, match="over the"):
        kinid.read_recording(npz)
