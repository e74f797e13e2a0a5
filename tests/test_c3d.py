"""The C3D reader: segment poses fitted to marker clusters (kinid.recording.formats.c3d)."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

import kinid
from kinid.errors import DataError
from kinid.plugins.manager import recording_formats
from kinid.recording.formats.c3d import read_c3d
from kinid.recording.formats.c3d_clusters import (
    COLLINEAR_TOLERANCE,
    SUBSET_CONDITION,
    fit_cluster_poses,
)

DATA = Path(__file__).resolve().parent / "data"
TINY = DATA / "tiny.c3d"
TINY_CLUSTERS = DATA / "tiny_clusters.json"


def _generator():
    spec = importlib.util.spec_from_file_location("make_tiny_c3d", DATA / "make_tiny_c3d.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gen = _generator()


@pytest.fixture
def ezc3d():
    return pytest.importorskip("ezc3d")


def _rotation_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest rotation angle (rad) between two stacks of rotations (small-angle accurate)."""
    return float((np.linalg.norm(a - b, axis=(1, 2)) / np.sqrt(2)).max())


def _tracked(pose: np.ndarray) -> np.ndarray:
    return ~np.isnan(pose[:, 0, 0])


def _expected_tracked(name: str) -> np.ndarray:
    flags = np.ones(gen.FRAMES, dtype=bool)
    start, stop = gen.NO_POSE[name]
    flags[start:stop] = False
    return flags


def _assert_exact(pose: np.ndarray, truth_mm: np.ndarray, name: str) -> None:
    tracked = _tracked(pose)
    np.testing.assert_array_equal(tracked, _expected_tracked(name))
    assert np.isnan(pose[~tracked]).all()
    assert _rotation_error(pose[tracked, :3, :3], truth_mm[tracked, :3, :3]) < 1e-6
    position_error = np.abs(pose[tracked, :3, 3] - truth_mm[tracked, :3, 3] * 1e-3).max()
    assert position_error < 1e-6


def _assert_first_frame_convention(pose: np.ndarray, truth_mm: np.ndarray, name: str) -> None:
    """Without a reference: R = I and t = centroid at the first complete frame, and the world
    frame relative motions between frames equal the true ones."""
    tracked = _tracked(pose)
    np.testing.assert_array_equal(tracked, _expected_tracked(name))
    labels, points = gen.marker_tracks()
    columns = [labels.index(m) for m in gen.SEGMENTS[name]]
    complete = np.flatnonzero(np.isfinite(points[:, columns]).all(axis=(1, 2)))
    k = int(complete[0])
    np.testing.assert_allclose(pose[k, :3, :3], np.eye(3), atol=1e-6)
    np.testing.assert_allclose(pose[k, :3, 3], points[k, columns].mean(axis=0) * 1e-3, atol=1e-6)
    truth = truth_mm.copy()
    truth[:, :3, 3] *= 1e-3
    frames = np.flatnonzero(tracked)
    a, b = frames[:-7], frames[7:]
    relative = pose[b] @ np.linalg.inv(pose[a])
    expected = truth[b] @ np.linalg.inv(truth[a])
    assert _rotation_error(relative[:, :3, :3], expected[:, :3, :3]) < 1e-6
    assert np.abs(relative[:, :3, 3] - expected[:, :3, 3]).max() < 1e-6


# --- the shipped file -------------------------------------------------------------------------


def test_c3d_is_a_registered_format():
    fmt = recording_formats().get("c3d")
    assert fmt.suffixes == (".c3d",)
    assert not fmt.can_write()


def test_shipped_file_is_what_the_generator_writes(ezc3d):
    shipped = ezc3d.c3d(str(TINY))
    labels, points = gen.marker_tracks()
    assert list(shipped["parameters"]["POINT"]["LABELS"]["value"]) == labels
    assert shipped["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
    read = np.transpose(shipped["data"]["points"][:3], (2, 1, 0))
    np.testing.assert_array_equal(np.isnan(read), np.isnan(points))  # gaps read back as NaN
    np.testing.assert_allclose(read, points, atol=1e-4, equal_nan=True)  # float32 storage
    assert json.loads(TINY_CLUSTERS.read_text()) == gen.cluster_definition()


def test_read_recording_uses_the_sidecar(ezc3d):
    recording = kinid.read_recording(TINY)
    assert recording.bodies == ["femur", "tibia"]
    assert recording.units == "mm"
    assert recording.meta["format"] == "c3d"
    np.testing.assert_allclose(recording.time, np.arange(gen.FRAMES) / 100.0)
    truth = gen.true_poses()
    _assert_exact(recording.poses["femur"], truth["femur"], "femur")  # reference given
    _assert_first_frame_convention(recording.poses["tibia"], truth["tibia"], "tibia")
    meta = recording.meta
    assert meta["frame_rate"] == 100.0
    assert meta["marker_count"] == 9
    assert meta["segments"] == gen.SEGMENTS
    assert meta["cluster_source"] == str(TINY_CLUSTERS)
    assert meta["reference_frames"] == {"femur": None, "tibia": 10}  # TIB1 is missing in 0-9
    assert meta["reconstructed_fraction"] == {"femur": 220 / 240, "tibia": 230 / 240}
    assert meta["unused_markers"] == ["LOOSE"]
    assert set(meta["rms_residual_mm"]) == {"femur", "tibia"}
    assert all(0 <= rms < 1e-3 for rms in meta["rms_residual_mm"].values())
    json.dumps(meta)


def test_read_c3d_with_a_dict_and_with_a_json_path(ezc3d, tmp_path):
    truth = gen.true_poses()
    both = gen.cluster_definition(with_reference=("femur", "tibia"))
    recording = read_c3d(TINY, clusters=both)
    assert recording.meta["cluster_source"] == "argument"
    for name in ("femur", "tibia"):
        _assert_exact(recording.poses[name], truth[name], name)
    path = tmp_path / "elsewhere.json"
    path.write_text(json.dumps(gen.cluster_definition(with_reference=())))
    recording = read_c3d(TINY, clusters=path)
    assert recording.meta["cluster_source"] == str(path)
    assert recording.meta["reference_frames"] == {"femur": 0, "tibia": 10}
    for name in ("femur", "tibia"):
        _assert_first_frame_convention(recording.poses[name], truth[name], name)


def test_only_one_segment_is_read_when_only_one_is_defined(ezc3d):
    definition = gen.cluster_definition()
    del definition["segments"]["tibia"]
    recording = read_c3d(TINY, clusters=definition)
    assert recording.bodies == ["femur"]
    assert recording.meta["unused_markers"] == ["TIB1", "TIB2", "TIB3", "TIB4", "LOOSE"]


def test_units_override_and_other_file_units(ezc3d, tmp_path):
    truth = gen.true_poses()
    as_metres = read_c3d(TINY, units="m")  # the same numbers read as metres
    assert as_metres.units == "m"
    femur_mm = kinid.read_recording(TINY).poses["femur"]
    np.testing.assert_allclose(as_metres.poses["femur"][:, :3, 3], femur_mm[:, :3, 3] * 1e3)
    labels, points = gen.marker_tracks()
    definition = gen.cluster_definition(with_reference=())
    for unit, factor in (("m", 1e-3), ("cm", 1e-1)):
        path = tmp_path / f"in_{unit}.c3d"
        gen.write_c3d(path, labels, points * factor, units=unit)
        recording = read_c3d(path, clusters=definition)
        assert recording.units == unit
        _assert_first_frame_convention(recording.poses["femur"], truth["femur"], "femur")
    spelled = tmp_path / "spelled.c3d"
    gen.write_c3d(spelled, labels, points, units=" Millimeters ")
    assert read_c3d(spelled, clusters=definition).units == "mm"


def test_missing_or_unknown_point_units(ezc3d, tmp_path):
    labels, points = gen.marker_tracks()
    definition = gen.cluster_definition()
    path = tmp_path / "nounits.c3d"
    gen.write_c3d(path, labels, points, units="")
    with pytest.raises(DataError, match="no POINT:UNITS") as info:
        read_c3d(path, clusters=definition)
    assert info.value.path == path
    recording = read_c3d(path, clusters=definition, units="mm")
    _assert_exact(recording.poses["femur"], gen.true_poses()["femur"], "femur")
    gen.write_c3d(path, labels, points, units="furlong")
    with pytest.raises(DataError, match="unsupported POINT:UNITS 'furlong'"):
        read_c3d(path, clusters=definition)
    with pytest.raises(DataError, match="unknown length unit 'inch'"):
        read_c3d(TINY, units="inch")


def test_other_rate(ezc3d, tmp_path):
    labels, points = gen.marker_tracks()
    path = tmp_path / "slow.c3d"
    gen.write_c3d(path, labels, points, rate=250.0)
    recording = read_c3d(path, clusters=gen.cluster_definition())
    np.testing.assert_allclose(recording.time, np.arange(gen.FRAMES) / 250.0)
    assert recording.meta["frame_rate"] == 250.0


# --- where the clusters come from ---------------------------------------------------------------


def test_dot_clusters_sidecar_and_two_sidecars(ezc3d, tmp_path):
    path = tmp_path / "walk.c3d"
    shutil.copy(TINY, path)
    sidecar = tmp_path / "walk.clusters.json"
    sidecar.write_text(json.dumps(gen.cluster_definition(with_reference=("femur", "tibia"))))
    recording = kinid.read_recording(path)
    assert recording.meta["cluster_source"] == str(sidecar)
    _assert_exact(recording.poses["tibia"], gen.true_poses()["tibia"], "tibia")
    shutil.copy(TINY_CLUSTERS, tmp_path / "walk_clusters.json")
    with pytest.raises(DataError, match="two cluster-definition sidecars"):
        kinid.read_recording(path)
    # An explicit definition wins over the sidecars.
    assert read_c3d(path, clusters=gen.cluster_definition()).meta["cluster_source"] == "argument"


def test_segments_from_marker_labels(ezc3d, tmp_path):
    labels, points = gen.marker_tracks()
    prefixed = [
        f"{segment}:{marker}" for segment, markers in gen.SEGMENTS.items() for marker in markers
    ] + [gen.LOOSE]
    path = tmp_path / "labelled.c3d"
    gen.write_c3d(path, prefixed, points)
    recording = kinid.read_recording(path)
    assert recording.meta["cluster_source"] == "labels"
    assert recording.meta["segments"] == {
        "femur": ["femur:FEM1", "femur:FEM2", "femur:FEM3", "femur:FEM4"],
        "tibia": ["tibia:TIB1", "tibia:TIB2", "tibia:TIB3", "tibia:TIB4"],
    }
    truth = gen.true_poses()
    for name in ("femur", "tibia"):
        _assert_first_frame_convention(recording.poses[name], truth[name], name)
    # A label group of two markers is refused, naming the segment.
    prefixed[0] = "femur_FEM1"
    prefixed[1] = "FEM2"
    gen.write_c3d(path, prefixed, points)
    with pytest.raises(DataError, match="has 2 marker") as info:
        kinid.read_recording(path)
    assert info.value.body == "femur"


def test_no_cluster_definition_at_all(ezc3d, tmp_path):
    path = tmp_path / "bare.c3d"
    shutil.copy(TINY, path)
    with pytest.raises(DataError, match="no cluster definition") as info:
        kinid.read_recording(path)
    message = str(info.value)
    assert "bare.clusters.json" in message and "'FEM1'" in message and "'LOOSE'" in message


# --- gaps and degenerate frames ---------------------------------------------------------------


def test_zero_coordinates_and_nan_are_gaps(ezc3d, tmp_path):
    ezc3d_module = ezc3d
    labels, points = gen.marker_tracks()
    path = tmp_path / "zeros.c3d"
    c3d = ezc3d_module.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d.add_parameter("POINT", "UNITS", "mm")
    data = np.ones((4, len(labels), gen.FRAMES))
    raw = np.where(np.isnan(points), 0.0, points)  # gaps as 0, 0, 0 with residual 0
    raw[5:8, labels.index("FEM4")] = np.nan  # and NaN coordinates
    data[:3] = raw.transpose(2, 1, 0)
    c3d["data"]["points"] = data
    c3d.write(str(path))
    recording = read_c3d(path, clusters=gen.cluster_definition())
    _assert_exact(recording.poses["femur"], gen.true_poses()["femur"], "femur")
    assert np.isnan(recording.poses["tibia"][200:210]).all()


def test_collinear_visible_markers_give_no_pose(ezc3d, tmp_path):
    reference = np.array([[0.0, 0, 0], [50, 0, 0], [120, 0, 0], [40, 60, 10]])  # 3 on a line
    truth = gen.true_poses()["femur"]
    points = np.einsum("fij,nj->fni", truth[:, :3, :3], reference) + truth[:, None, :3, 3]
    points[30:60, 3] = np.nan  # only the collinear three remain
    labels = ["R1", "R2", "R3", "R4"]
    path = tmp_path / "rod.c3d"
    gen.write_c3d(path, labels, points)
    definition = {
        "segments": {"rod": labels},
        "reference": {"rod": {m: reference[k].tolist() for k, m in enumerate(labels)}},
    }
    pose = read_c3d(path, clusters=definition).poses["rod"]
    tracked = _tracked(pose)
    assert not tracked[30:60].any()
    assert tracked[:30].all() and tracked[60:].all()
    assert _rotation_error(pose[tracked, :3, :3], truth[tracked, :3, :3]) < 1e-6
    # Collinear reference markers are refused outright.
    definition["reference"]["rod"]["R4"] = [200.0, 0.0, 0.0]
    with pytest.raises(DataError, match="collinear") as info:
        read_c3d(path, clusters=definition)
    assert info.value.body == "rod"


def test_segment_never_reconstructed(ezc3d, tmp_path):
    labels, points = gen.marker_tracks()
    points[:, labels.index("TIB1")] = np.nan
    points[:, labels.index("TIB2")] = np.nan
    path = tmp_path / "lost.c3d"
    gen.write_c3d(path, labels, points)
    with pytest.raises(DataError, match="no frame shows all 4 markers") as info:
        read_c3d(path, clusters=gen.cluster_definition())
    assert info.value.body == "tibia"
    recording = read_c3d(path, clusters=gen.cluster_definition(("femur", "tibia")))
    assert recording.bodies == ["femur"]
    assert recording.meta["untracked_bodies"] == ["tibia"]
    assert recording.meta["rms_residual_mm"]["tibia"] is None
    only_tibia = gen.cluster_definition(("tibia",))
    del only_tibia["segments"]["femur"]
    with pytest.raises(DataError, match="no segment has 3 non-collinear visible markers"):
        read_c3d(path, clusters=only_tibia)


def test_fit_cluster_poses_recovers_random_motions_and_never_reflects():
    rng = np.random.default_rng(3)
    reference = rng.normal(size=(5, 3)) * 50
    q, _ = np.linalg.qr(rng.normal(size=(100, 3, 3)))
    rotations = q * np.sign(np.linalg.det(q))[:, None, None]
    translations = rng.normal(size=(100, 3)) * 100
    points = np.einsum("fij,nj->fni", rotations, reference) + translations[:, None]
    poses, rms = fit_cluster_poses(reference, points)
    np.testing.assert_allclose(poses[:, :3, :3], rotations, atol=1e-12)
    np.testing.assert_allclose(poses[:, :3, 3], translations, atol=1e-9)
    assert rms.max() < 1e-9
    mirrored = points * np.array([1.0, 1.0, -1.0])  # no proper rotation fits exactly
    poses, rms = fit_cluster_poses(reference, mirrored)
    np.testing.assert_allclose(np.linalg.det(poses[:, :3, :3]), 1.0, atol=1e-12)
    assert (rms > 1.0).all()
    planar = reference * np.array([1.0, 1.0, 0.0])  # rank-2 cross-covariance
    points = np.einsum("fij,nj->fni", rotations, planar) + translations[:, None]
    poses, _ = fit_cluster_poses(planar, points)
    np.testing.assert_allclose(poses[:, :3, :3], rotations, atol=1e-9)


def test_fit_cluster_poses_needs_three_non_collinear_visible_markers():
    reference = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    points = np.repeat(reference[None] + 5.0, 4, axis=0)
    visible = np.array([[1, 1, 1, 1], [1, 1, 0, 0], [1, 1, 1, 0], [1, 1, 0, 0]], dtype=bool)
    points[3, 2:] = np.nan  # NaN marks a marker missing as well
    poses, rms = fit_cluster_poses(reference, points, visible)
    assert np.isfinite(poses[[0, 2]]).all() and np.isnan(poses[[1, 3]]).all()
    assert np.isnan(rms[[1, 3]]).all()
    line = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, COLLINEAR_TOLERANCE / 10, 0]])
    poses, _ = fit_cluster_poses(line, line[None])
    assert np.isnan(poses).all()


def test_three_nearly_collinear_markers_of_four_give_no_pose():
    """Hidden, the fourth marker leaves three whose spread across their line (1 mm against
    40 mm along it) fixes the rotation about it badly: 0.5 mm of noise turns such fits by tens
    of degrees, so the frame has no pose; a well-spread three of the same cluster keeps one."""
    reference = np.array(
        [[0.0, 0, 0], [0.02, 0.001, 0], [0.04, -0.0005, 0.0005], [0.01, 0.03, 0.03]]
    )
    rng = np.random.default_rng(0)
    points = reference[None] + rng.normal(0.0, 5e-4, (200, 4, 3))
    visible = np.ones((200, 4), dtype=bool)
    visible[:100, 3] = False  # the near-line three
    visible[100:, 1] = False  # markers 0, 2 and 3: a wide triangle
    poses, _ = fit_cluster_poses(reference, points, visible)
    assert np.isnan(poses[:100]).all()
    assert np.isfinite(poses[100:]).all()
    angles = np.degrees(
        np.arccos(np.clip((np.trace(poses[100:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1))
    )
    assert angles.max() < 5.0
    # the same near-line three are used where nothing better was ever seen (a 3-marker cluster)
    three = fit_cluster_poses(reference[:3], points[:, :3])[0]
    assert np.isfinite(three).all() and SUBSET_CONDITION > 1.0


# --- errors -----------------------------------------------------------------------------------


def test_ezc3d_missing(monkeypatch):
    monkeypatch.setitem(sys.modules, "ezc3d", None)
    with pytest.raises(DataError, match="pip install ezc3d") as info:
        kinid.read_recording(TINY)
    assert info.value.path == TINY


def test_corrupt_and_truncated_files(ezc3d, tmp_path):
    garbage = tmp_path / "garbage.c3d"
    garbage.write_bytes(b"not a c3d file at all\n" * 100)
    with pytest.raises(DataError, match="is not a C3D file") as info:
        kinid.read_recording(garbage)
    assert info.value.path == garbage
    empty = tmp_path / "empty.c3d"
    empty.write_bytes(b"")
    with pytest.raises(DataError, match="is not a C3D file"):
        kinid.read_recording(empty)
    data = TINY.read_bytes()
    damaged = tmp_path / "damaged.c3d"
    damaged.write_bytes(data[:512] + b"\xff" * 64 + data[576:])  # the parameter section
    with pytest.raises(DataError, match="damaged"):
        kinid.read_recording(damaged)
    truncated = tmp_path / "truncated.c3d"
    truncated.write_bytes(data[: len(data) // 2])
    shutil.copy(TINY_CLUSTERS, tmp_path / "truncated_clusters.json")
    with pytest.raises(DataError, match="truncated"):
        kinid.read_recording(truncated)
    with pytest.raises(DataError, match="no such file"):
        read_c3d(tmp_path / "absent.c3d")


def test_cluster_marker_not_in_file(ezc3d):
    definition = gen.cluster_definition()
    definition["segments"]["tibia"][2] = "TIB9"
    with pytest.raises(DataError, match="'TIB9' are not in the file") as info:
        read_c3d(TINY, clusters=definition)
    assert info.value.body == "tibia" and info.value.path == TINY
    assert "'FEM1', 'FEM2'" in str(info.value) and "'LOOSE'" in str(info.value)


def test_marker_label_twice_in_file(ezc3d, tmp_path):
    labels, points = gen.marker_tracks()
    labels[-1] = "TIB1"
    path = tmp_path / "twice.c3d"
    gen.write_c3d(path, labels, points)
    with pytest.raises(DataError, match="more than once") as info:
        read_c3d(path, clusters=gen.cluster_definition())
    assert info.value.body == "tibia"


@pytest.mark.parametrize(
    ("change", "message", "body"),
    [
        (lambda d: d["segments"].__setitem__("tibia", ["TIB1", "TIB2"]), "has 2 marker", "tibia"),
        (lambda d: d.__setitem__("segment", {}), "unknown cluster-definition key", None),
        (lambda d: d.pop("segments"), "needs a non-empty 'segments'", None),
        (lambda d: d["segments"].__setitem__("tibia", "TIB1"), "list of marker labels", "tibia"),
        (
            lambda d: d["segments"].__setitem__("tibia", ["TIB1", "TIB1", "TIB2"]),
            "listed twice",
            "tibia",
        ),
        (
            lambda d: d["segments"]["tibia"].__setitem__(0, "FEM1"),
            "also in segment 'femur'",
            "tibia",
        ),
        (lambda d: d["reference"].__setitem__("knee", {}), "names segment 'knee'", None),
        (lambda d: d["reference"]["femur"].pop("FEM3"), "lacking FEM3", "femur"),
        (
            lambda d: d["reference"]["femur"].__setitem__("FEM9", [0, 0, 0]),
            "not in the segment: FEM9",
            "femur",
        ),
        (
            lambda d: d["reference"]["femur"].__setitem__("FEM2", [1.0, "x", 2.0]),
            "three finite numbers",
            "femur",
        ),
        (lambda d: d.__setitem__("reference", []), "'reference' must be an object", None),
    ],
)
def test_bad_cluster_definitions(ezc3d, tmp_path, change, message, body):
    definition = gen.cluster_definition()
    change(definition)
    with pytest.raises(DataError, match=message) as info:
        read_c3d(TINY, clusters=definition)
    assert info.value.body == body and info.value.path == TINY
    path = tmp_path / "tiny.clusters.json"  # the same through a sidecar names the JSON file
    shutil.copy(TINY, tmp_path / "tiny.c3d")
    path.write_text(json.dumps(definition))
    with pytest.raises(DataError, match=message) as info:
        kinid.read_recording(tmp_path / "tiny.c3d")
    assert info.value.path == path


def test_bad_json_files(ezc3d, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"segments": {"femur": ["FEM1", "FEM2",]}}')
    with pytest.raises(DataError, match="line 1 column .*not valid JSON") as info:
        read_c3d(TINY, clusters=path)
    assert info.value.path == path
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(DataError, match="not UTF-8"):
        read_c3d(TINY, clusters=path)
    path.write_text("[1, 2]")
    with pytest.raises(DataError, match="must be a JSON object"):
        read_c3d(TINY, clusters=path)
    with pytest.raises(DataError, match="no such cluster-definition file"):
        read_c3d(TINY, clusters=tmp_path / "absent.json")


# --- damaged headers and parameter sections (each of these crashed ezc3d itself) -------------


def _parameter_record(data: bytes, group: str, name: str) -> int:
    """Byte offset of the record of parameter ``GROUP:NAME`` in an Intel-order C3D file."""
    position = (data[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    records: list[tuple[int, str, int]] = []
    while True:
        length = abs(int.from_bytes(data[position : position + 1], "little", signed=True))
        if length == 0:
            break
        number = int.from_bytes(data[position + 1 : position + 2], "little", signed=True)
        label = data[position + 2 : position + 2 + length].decode()
        if number < 0:
            groups[-number] = label
        else:
            records.append((number, label, position))
        at = position + 2 + length
        step = int.from_bytes(data[at : at + 2], "little", signed=True)
        if step == 0:
            break
        position = at + step
    return next(p for g, label, p in records if groups[g] == group and label == name)


def _patched(*changes: tuple[str, str, str, int]) -> bytes:
    """tiny.c3d with bytes of parameter records set: per ``(group, name, field, value)`` the
    record's ``group`` number, data ``type``, dimension count ``dims`` or (for a parameter with
    one empty dimension) ``description`` length."""
    data = bytearray(TINY.read_bytes())
    for group, name, field, value in changes:
        record = _parameter_record(bytes(data), group, name)
        after_name = record + 2 + len(name)  # the 2-byte offset to the next record
        offset = {
            "group": record + 1,
            "type": after_name + 2,
            "dims": after_name + 3,
            "description": after_name + 5,
        }[field]
        data[offset] = value
    return bytes(data)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        # Each of these made ezc3d itself crash (segmentation fault) before the checks.
        ([("ANALOG", "LABELS", "dims", 148)], "148 dimensions (at most 7"),
        ([("POINT", "FRAMES", "dims", 173)], "173 dimensions (at most 7"),
        ([("ANALOG", "FORMAT", "dims", 0)], "0 dimensions (at most 7, at least 1 for text)"),
        ([("ANALOG", "USED", "type", 0xFF)], "0 dimensions (at most 7, at least 1 for text)"),
        ([("ROTATION", "RATIO", "dims", 2)], "ROTATION:RATIO must hold a number; got no value"),
        ([("ROTATION", "LABELS", "group", 0xFB)], "the next record starts at byte 1060, inside"),
        ([("FORCE_PLATFORM", "CHANNEL", "description", 255)], "the next record starts at"),
        # These ezc3d refused with an OSError; the checks name what is wrong.
        (
            [("ANALOG", "USED", "type", 0xFF), ("ANALOG", "USED", "dims", 1)],
            "ANALOG:USED must hold a number; got text",
        ),
        ([("ROTATION", "USED", "group", 0xFB)], "a second group numbered 5 or named 'EZC3D'"),
        ([("POINT", "USED", "type", 3)], "unknown data type 3"),
    ],
    ids=[
        "dims",
        "dims-frames",
        "text-0-dims",
        "count-as-text",
        "empty-count",
        "param-as-group",
        "description",
        "text-count",
        "group-twice",
        "type",
    ],
)
def test_damaged_parameter_records_are_refused(ezc3d, tmp_path, changes, message):
    path = tmp_path / "take.c3d"
    path.write_bytes(_patched(*changes))
    shutil.copy(TINY_CLUSTERS, tmp_path / "take_clusters.json")
    with pytest.raises(DataError) as info:
        kinid.read_recording(path)
    assert message in str(info.value) and "a damaged file" in str(info.value)
    assert str(info.value).startswith(f"{path}: parameter record ")
    assert info.value.path == path


def test_damaged_header_words_are_refused(ezc3d, tmp_path):
    data = TINY.read_bytes()
    path = tmp_path / "take.c3d"
    shutil.copy(TINY_CLUSTERS, tmp_path / "take_clusters.json")
    cases = [
        (16, 2, r"puts the data section at block 2 \(byte 512\), inside the header or the"),
        (8, 300, "the header says 300 frames but the file holds only 241"),  # last frame
    ]
    for offset, value, message in cases:
        damaged = bytearray(data)
        damaged[offset : offset + 2] = value.to_bytes(2, "little")
        path.write_bytes(bytes(damaged))
        with pytest.raises(DataError, match=message):
            kinid.read_recording(path)
    damaged = bytearray(data)
    damaged[512 + 3] = 80  # the processor type
    path.write_bytes(bytes(damaged))
    with pytest.raises(DataError, match="unknown processor type 80"):
        kinid.read_recording(path)
