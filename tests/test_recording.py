"""Recording validation and the recording file readers/writers (npz, npy, csv)."""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinid
from kinid.errors import DataError, PluginError
from kinid.geometry import np_matrix_to_quat, np_quat_to_matrix
from kinid.plugins.manager import recording_formats
from kinid.recording.format import RecordingFormat
from kinid.recording.formats.kinid_csv import CSV_COMPONENTS
from kinid.recording.io import read_recording, write_recording
from kinid.recording.recording import Recording

from .conftest import SHARED_DATA

HAND_POSES = SHARED_DATA / "hand_testbench" / "poses.npz"


def rigid_poses(frames: int, seed: int = 0, missing: float = 0.0) -> np.ndarray:
    """``(frames, 4, 4)`` random rigid transforms; a ``missing`` share of frames is NaN."""
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (frames, 1, 1))
    for frame in range(frames):
        poses[frame, :3, :3] = np_quat_to_matrix(rng.normal(size=4))
    poses[:, :3, 3] = rng.uniform(-2.0, 2.0, size=(frames, 3))
    if missing:
        drop = rng.random(frames) < missing
        drop[0] = False  # keep every body tracked at least once
        poses[drop] = np.nan
    return poses


def sample_recording(frames: int = 20, with_time: bool = True) -> Recording:
    poses = {
        "base": rigid_poses(frames, seed=1),
        "thumb tip.v2": rigid_poses(frames, seed=2, missing=0.3),
        "index": rigid_poses(frames, seed=3, missing=0.1),
    }
    time = 0.01 * np.arange(frames) + 0.123456789 if with_time else None
    return Recording.from_arrays(poses, time)


def assert_same(a: Recording, b: Recording) -> None:
    assert a.bodies == b.bodies
    for name in a.bodies:
        np.testing.assert_array_equal(np.isnan(a.poses[name]), np.isnan(b.poses[name]))
        np.testing.assert_allclose(a.poses[name], b.poses[name], rtol=0, atol=1e-12)
    if a.time is None:
        assert b.time is None
    else:
        np.testing.assert_allclose(a.time, b.time, rtol=0, atol=1e-12)


def csv_text(rows: list[str], header: str | None = None, comments: str = "") -> str:
    if header is None:
        header = "time," + ",".join(f"hand.{c}" for c in CSV_COMPONENTS)
    return comments + header + "\n" + "".join(row + "\n" for row in rows)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --- Recording.from_arrays ----------------------------------------------------------------------


def _bad_bottom() -> np.ndarray:
    poses = rigid_poses(4)
    poses[2, 3, 0] = 0.5
    return poses


def _sheared() -> np.ndarray:
    poses = rigid_poses(4)
    poses[1, :3, :3] *= 1.1
    return poses


def _reflected() -> np.ndarray:
    poses = rigid_poses(4)
    poses[3, :3, 0] *= -1.0
    return poses


def _infinite() -> np.ndarray:
    poses = rigid_poses(4)
    poses[0, 0, 3] = np.inf
    return poses


@pytest.mark.parametrize(
    ("poses", "kwargs", "expected", "body"),
    [
        ({"a": rigid_poses(4)}, {"units": "inch"}, "unknown length unit 'inch'; valid: m", None),
        ({}, {}, "no tracked bodies", None),
        ({"a": np.zeros((4, 3, 4))}, {}, "shape (frames, 4, 4); got (4, 3, 4)", "a"),
        (
            {"a": rigid_poses(4), "b": rigid_poses(5)},
            {},
            "has 5 frames but other bodies have 4",
            "b",
        ),
        ({"a": _infinite()}, {}, "infinite", "a"),
        ({"a": _bad_bottom()}, {}, "frame 2: the bottom row", "a"),
        ({"a": _sheared()}, {}, "frame 1: the rotation is not orthonormal", "a"),
        ({"a": _reflected()}, {}, "frame 3: the rotation is not orthonormal", "a"),
        ({"a": rigid_poses(4), "b": np.full((4, 4, 4), np.nan)}, {}, "never tracked", "b"),
        ({"a": rigid_poses(4)}, {"time": [0.0, 1.0]}, "time has 2 entries but", None),
        ({"a": rigid_poses(4)}, {"time": [0.0, 1.0, np.nan, 3.0]}, "time contains NaN", None),
        ({"a": np.array([["x"]])}, {}, "not numeric", "a"),
        ({"a": rigid_poses(4)}, {"time": ["x", "y", "z", "w"]}, "time is not numeric", None),
    ],
    ids=[
        "unit",
        "no-bodies",
        "shape",
        "frame-count",
        "inf",
        "bottom-row",
        "non-orthonormal",
        "det-minus-one",
        "never-tracked",
        "time-length",
        "time-nan",
        "non-numeric",
        "time-non-numeric",
    ],
)
def test_from_arrays_errors(poses, kwargs, expected, body) -> None:
    time = kwargs.pop("time", None)
    with pytest.raises(DataError) as info:
        Recording.from_arrays(poses, time, source="take.npz", **kwargs)
    message = str(info.value)
    assert expected in message
    assert message.startswith("take.npz")
    assert info.value.path == Path("take.npz")
    if body is not None:
        assert info.value.body == body
        assert f"body {body!r}" in message


def test_det_minus_one_reports_determinant() -> None:
    with pytest.raises(DataError, match=r"det = -1"):
        Recording.from_arrays({"a": _reflected()})


def test_nan_frames_are_kept_as_missing() -> None:
    poses = rigid_poses(5)
    poses[1, 0, 3] = np.nan  # a partial NaN makes the whole pose missing
    poses[3] = np.nan
    recording = Recording.from_arrays({"a": poses, "b": rigid_poses(5, seed=4)})
    assert recording.n_frames == 5
    assert np.isnan(recording.poses["a"][1]).all()
    assert np.isnan(recording.poses["a"][3]).all()
    np.testing.assert_array_equal(recording.tracked()["a"], [True, False, True, False, True])
    assert recording.missing_fraction() == pytest.approx(0.2)
    assert not np.isnan(poses[1, 0, 0])  # the input is not modified


def test_units_are_converted_to_metres() -> None:
    poses = rigid_poses(3)
    recording = Recording.from_arrays({"a": poses}, units="mm")
    assert recording.units == "mm"
    np.testing.assert_allclose(recording.poses["a"][:, :3, 3], poses[:, :3, 3] * 1e-3)
    np.testing.assert_array_equal(recording.poses["a"][:, :3, :3], poses[:, :3, :3])
    cm = Recording.from_arrays({"a": poses}, units="cm")
    np.testing.assert_allclose(cm.poses["a"][:, :3, 3], poses[:, :3, 3] * 1e-2)


def test_rename() -> None:
    recording = sample_recording()
    renamed = recording.rename({"index": "ZF_DIP"})
    assert renamed.bodies == ["base", "thumb tip.v2", "ZF_DIP"]
    assert renamed.poses["ZF_DIP"] is recording.poses["index"]
    assert recording.bodies == ["base", "thumb tip.v2", "index"]
    with pytest.raises(DataError, match=r"'nope', which is not in the data; data bodies: base"):
        recording.rename({"nope": "x"})
    with pytest.raises(DataError, match=r"two data bodies are mapped onto 'base'"):
        recording.rename({"index": "base"})


def test_select_rate_summary() -> None:
    recording = sample_recording(frames=10)
    assert recording.rate() == pytest.approx(100.0)
    part = recording.select(np.arange(10) % 2 == 0)
    assert part.n_frames == 5
    assert part.rate() == pytest.approx(50.0)
    np.testing.assert_array_equal(part.poses["base"], recording.poses["base"][::2])
    picked = recording.select(np.array([3, 1]))
    np.testing.assert_array_equal(picked.time, recording.time[[3, 1]])
    untimed = sample_recording(with_time=False)
    assert untimed.rate() is None
    assert "rate unknown" in untimed.summary()
    summary = recording.summary()
    assert summary.startswith("10 frames, 3 bodies (base, thumb tip.v2, index), 100 Hz, ")
    assert f"{100 * recording.missing_fraction():.1f} % missing" in summary


def test_missing_fraction_counts_frame_body_pairs() -> None:
    a = rigid_poses(4)
    a[:2] = np.nan
    recording = Recording.from_arrays({"a": a, "b": rigid_poses(4)})
    assert recording.missing_fraction() == pytest.approx(2 / 8)


# --- npz / npy ----------------------------------------------------------------------------------


@pytest.mark.parametrize("with_time", [True, False])
@pytest.mark.parametrize("suffix", ["npz", "csv"])
def test_round_trip(tmp_path: Path, suffix: str, with_time: bool) -> None:
    recording = sample_recording(with_time=with_time)
    assert 0 < recording.missing_fraction() < 0.5
    path = tmp_path / "sub" / f"take.{suffix}"
    write_recording(recording, path)
    back = read_recording(path)
    assert_same(recording, back)
    assert back.meta["format"] == suffix
    assert back.units == "m"
    assert back.source == str(path)
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary files left


def test_csv_writer_output(tmp_path: Path) -> None:
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[0, :3, 3] = [0.1, 0.0, -2.5]
    poses[1] = np.nan
    recording = Recording.from_arrays(
        {"a": poses, "b": rigid_poses(2)}, [0.0, 0.5], source="x", units="m"
    )
    path = tmp_path / "out.csv"
    write_recording(recording, path)
    lines = path.read_text().splitlines()
    assert "# units: m" in lines
    assert lines[2].startswith("time,a.x,a.y,a.z,a.qw,a.qx,a.qy,a.qz,b.x,")
    assert lines[3].startswith("0,0.1,0,-2.5,1.0,0,0,0,")
    assert lines[4].startswith("0.5,,,,,,,,")
    quats = np.array([[float(v) for v in line.split(",")[11:15]] for line in lines[3:]])
    assert (quats[:, 0] >= 0).all()


def test_npz_units_and_time(tmp_path: Path) -> None:
    poses = rigid_poses(3)
    path = tmp_path / "take.npz"
    np.savez(path, hand=poses, time=np.array([0.0, 0.1, 0.2]), units=np.array("mm"))
    recording = read_recording(path)
    assert recording.units == "mm"
    np.testing.assert_allclose(recording.poses["hand"][:, :3, 3], poses[:, :3, 3] * 1e-3)
    np.testing.assert_allclose(recording.time, [0.0, 0.1, 0.2])
    override = read_recording(path, units="cm")
    assert override.units == "cm"
    np.testing.assert_allclose(override.poses["hand"][:, :3, 3], poses[:, :3, 3] * 1e-2)


@pytest.mark.parametrize(
    ("arrays", "expected"),
    [
        ({"hand": np.zeros((3, 4))}, r"body 'hand': array 'hand' has shape \(3, 4\)"),
        ({"hand": rigid_poses(3), "junk": np.zeros(5)}, r"array 'junk' has shape \(5,\)"),
        ({"hand": rigid_poses(3), "units": np.array(["mm"])}, r"'units' must be a 0-d string"),
        ({"hand": rigid_poses(3), "units": np.array("inch")}, r"unknown length unit 'inch'"),
        ({"hand": rigid_poses(3), "time": np.zeros((3, 1))}, r"'time' must be a \(frames,\)"),
        ({"hand": np.array(["a", "b"])}, r"array 'hand' holds <U1 values; expected numbers"),
        ({}, r"no tracked bodies"),
    ],
)
def test_npz_content_errors(tmp_path: Path, arrays: dict, expected: str) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(DataError, match=expected) as info:
        read_recording(path)
    assert str(info.value).startswith(str(path))


def test_npz_writer_refuses_reserved_body_names(tmp_path: Path) -> None:
    recording = Recording.from_arrays({"time": rigid_poses(2)})
    with pytest.raises(DataError, match="reserved key"):
        write_recording(recording, tmp_path / "x.npz")
    write_recording(recording, tmp_path / "x.csv")  # fine in CSV
    assert read_recording(tmp_path / "x.csv").bodies == ["time"]


def test_npz_body_named_like_savez_arguments(tmp_path: Path) -> None:
    recording = Recording.from_arrays({"file": rigid_poses(2), "allow_pickle": rigid_poses(2)})
    write_recording(recording, tmp_path / "x.npz")
    assert read_recording(tmp_path / "x.npz").bodies == ["file", "allow_pickle"]


def test_npz_object_array_is_not_unpickled(tmp_path: Path) -> None:
    path = tmp_path / "obj.npz"
    np.savez(path, hand=np.array([{"x": 1}], dtype=object))
    with pytest.raises(DataError, match="cannot read as an npz archive"):
        read_recording(path, allow_pickle=True)


def test_npy_needs_allow_pickle(tmp_path: Path) -> None:
    poses = {"hand": rigid_poses(4).astype(np.float32), "thumb": rigid_poses(4, seed=5)}
    path = tmp_path / "take.npy"
    np.save(path, poses)
    with pytest.raises(DataError, match="unpickling can run arbitrary code.*--allow-pickle"):
        read_recording(path)
    recording = read_recording(path, allow_pickle=True)
    assert recording.bodies == ["hand", "thumb"]
    assert recording.meta["format"] == "npy"
    np.testing.assert_allclose(recording.poses["thumb"], poses["thumb"])
    np.testing.assert_allclose(recording.poses["hand"], poses["hand"], atol=1e-6)


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (np.zeros((3, 4, 4)), r"holds a float64 array of shape \(3, 4, 4\), not a dict"),
        ([1, 2], r"holds a int64 array"),
        ("text", r"holds a <U4 array"),
    ],
)
def test_npy_not_a_dict(tmp_path: Path, content, expected: str) -> None:
    path = tmp_path / "take.npy"
    np.save(path, content)
    with pytest.raises(DataError, match=expected):
        read_recording(path, allow_pickle=True)


def test_npy_pickled_non_dict(tmp_path: Path) -> None:
    path = tmp_path / "take.npy"
    np.save(path, np.array(["a", 1], dtype=object))
    with pytest.raises(DataError, match=r"holds a object array of shape \(2,\)"):
        read_recording(path, allow_pickle=True)
    np.save(path, np.array(None, dtype=object))
    with pytest.raises(DataError, match=r"holds a pickled NoneType"):
        read_recording(path, allow_pickle=True)


def _npy_bytes(content: dict, protocol: int = 3) -> bytes:
    """An .npy file of a pickled dict as ``np.save`` writes it, with the pickle ``protocol``."""
    holder = np.empty((), dtype=object)
    holder[()] = content
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, np.lib.format.header_data_from_array_1_0(holder))
    return buffer.getvalue() + pickle.dumps(holder, protocol=protocol)


class _Hostile:
    """Pickles as a call of os.system, as a malicious .npy would."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_npy_pickle_runs_no_code(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "evil.npy"
    np.save(path, {"hand": rigid_poses(2), "x": _Hostile(marker)}, allow_pickle=True)
    with pytest.raises(DataError, match=r"refers to (posix|nt)\.system; only NumPy arrays"):
        read_recording(path, allow_pickle=True)
    assert not marker.exists()


def test_npy_arrays_are_rebuilt_exactly(tmp_path: Path) -> None:
    # float32, big-endian and Fortran-ordered arrays, bytes units, numpy 1.x module names.
    poses = rigid_poses(5, seed=3)
    content = {
        "a": poses.astype(np.float32),
        "b": poses.astype(">f8"),
        "c": np.asfortranarray(poses),
        "time": np.arange(5, dtype=">i4"),
        "units": np.array(b"mm"),
    }
    path = tmp_path / "take.npy"
    protocol3 = _npy_bytes(content)
    old_names = protocol3.replace(b"numpy._core.", b"numpy.core.")  # GLOBAL opcodes are text
    assert b"numpy.core.multiarray" in old_names
    expected = poses.copy()
    expected[:, :3, 3] *= 1e-3
    for data in (protocol3, old_names, _npy_bytes(content, protocol=4)):
        path.write_bytes(data)
        recording = read_recording(path, allow_pickle=True)
        np.testing.assert_array_equal(recording.poses["b"], expected)
        np.testing.assert_array_equal(recording.poses["c"], expected)
        np.testing.assert_allclose(recording.poses["a"], expected, atol=1e-6)
        np.testing.assert_array_equal(recording.time, np.arange(5.0))


def test_npy_array_data_that_does_not_fit_its_shape(tmp_path: Path) -> None:
    poses = rigid_poses(3)
    data = _npy_bytes({"hand": poses})
    raw = poses.tobytes()
    opcode = b"B" + len(raw).to_bytes(4, "little") + raw  # BINBYTES: the array's data
    assert opcode in data
    short = data.replace(opcode, b"B" + (len(raw) - 8).to_bytes(4, "little") + raw[:-8])
    path = tmp_path / "short.npy"
    path.write_bytes(short)
    with pytest.raises(DataError, match=r"needs 384 bytes; the file holds 376"):
        read_recording(path, allow_pickle=True)


def test_npy_damaged_dtype_flags_do_not_reach_numpy(tmp_path: Path) -> None:
    # A flipped flags byte in the pickled float64 dtype makes np.load raise RuntimeError
    # ("get_clear_loop not set") and can corrupt the interpreter; kinid never builds that dtype.
    poses = rigid_poses(3)
    data = bytearray(_npy_bytes({"hand": poses}))
    state = b"J\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00t"  # (..., elsize -1, align -1, flags 0)
    at = data.index(state, data.index(b"f8")) + len(state) - 2
    data[at] = 63  # flags: "holds object references"
    path = tmp_path / "flags.npy"
    path.write_bytes(bytes(data))
    np.testing.assert_array_equal(read_recording(path, allow_pickle=True).poses["hand"], poses)


@pytest.mark.parametrize("name", ["junk.npz", "junk.npy"])
@pytest.mark.parametrize("prefix", [b"", b"PK\x03\x04", b"\x93NUMPY\x01\x00"])
def test_corrupt_binary_files(tmp_path: Path, name: str, prefix: bytes) -> None:
    path = tmp_path / name
    path.write_bytes(prefix + np.random.default_rng(0).bytes(300))
    with pytest.raises(DataError) as info:
        read_recording(path, allow_pickle=True)
    assert str(info.value).startswith(str(path))


def test_truncated_npz(tmp_path: Path) -> None:
    path = tmp_path / "take.npz"
    write_recording(sample_recording(), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match="cannot read as an npz archive"):
        read_recording(path)


# --- csv ----------------------------------------------------------------------------------------


def test_csv_reading(tmp_path: Path) -> None:
    header = "time," + ",".join(f"thumb.tip.{c}" for c in CSV_COMPONENTS)
    header += "," + ",".join(f" ZF DP.{c.upper()}" for c in reversed(CSV_COMPONENTS))
    rows = [
        "0.0,1,2,3,1,0,0,0, 0.7071068,0,0,0.7071068,30,20,10",
        "0.5,1,2,3,1.004,0,0,0,,,,,,,",  # a slightly unnormalised quaternion; ZF DP missing
        "1.0,4,5,6,0,1,0,0,0.7071068,0,0,NaN,30,20,10",  # a NaN cell: ZF DP missing
        "",
    ]
    path = write(tmp_path, "take.csv", csv_text(rows, header, comments="# made by hand\n\n"))
    recording = read_recording(path)
    assert recording.bodies == ["thumb.tip", "ZF DP"]
    assert recording.units == "m"
    np.testing.assert_allclose(recording.time, [0.0, 0.5, 1.0])
    tip = recording.poses["thumb.tip"]
    np.testing.assert_allclose(tip[0], np.eye(4) + _translation(1, 2, 3))
    np.testing.assert_allclose(tip[1, :3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(tip[2, :3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    dp = recording.poses["ZF DP"]
    np.testing.assert_array_equal(recording.tracked()["ZF DP"], [True, False, False])
    # columns were reversed: qz=0.707.., qy=0, qx=0, qw=0.707.., z=30, y=20, x=10
    np.testing.assert_allclose(dp[0, :3, 3], [10, 20, 30])
    np.testing.assert_allclose(dp[0, :3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-7)


def _translation(x: float, y: float, z: float) -> np.ndarray:
    out = np.zeros((4, 4))
    out[:3, 3] = [x, y, z]
    return out


def test_csv_without_time(tmp_path: Path) -> None:
    header = ",".join(f"hand.{c}" for c in CSV_COMPONENTS)
    path = write(tmp_path, "take.csv", csv_text(["1,2,3,1,0,0,0"], header))
    recording = read_recording(path)
    assert recording.time is None
    assert recording.n_frames == 1


def test_csv_units_comment_and_override(tmp_path: Path) -> None:
    text = csv_text(["0,100,200,300,1,0,0,0"], comments="# exported\n#  Units :  MM \n")
    path = write(tmp_path, "take.csv", text)
    recording = read_recording(path)
    assert recording.units == "mm"
    np.testing.assert_allclose(recording.poses["hand"][0, :3, 3], [0.1, 0.2, 0.3])
    overridden = read_recording(path, units="m")
    np.testing.assert_allclose(overridden.poses["hand"][0, :3, 3], [100, 200, 300])
    bad = write(tmp_path, "bad.csv", csv_text(["0,1,2,3,1,0,0,0"], comments="# units: inch\n"))
    with pytest.raises(DataError, match=r"line 1: unknown unit 'inch'.*valid: m, cm, mm"):
        read_recording(bad)
    assert read_recording(bad, units="cm").units == "cm"


def _header(*columns: str) -> str:
    return ",".join(columns)


HAND = [f"hand.{c}" for c in CSV_COMPONENTS]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            csv_text(["0,1,2,3,1,0,0"], _header("time", *HAND[:-1])),
            r"body 'hand': line 1: the body lacks column\(s\) \.qz;",
        ),
        (
            csv_text(["1,2,3,1,0,0,0,0"], _header(*HAND, "speed")),
            r"line 1: unknown column 8 'speed'; expected 'time' \(first\), '<body>.<x\|y",
        ),
        (
            csv_text(["1,2,3,1,0,0,0,0"], _header(*HAND, "hand.w")),
            r"unknown column 8 'hand.w'",
        ),
        (
            csv_text(["1,2,3,1,0,0,0,0"], _header(*HAND, "hand.x")),
            r"body 'hand': line 1: column 'hand.x' appears twice",
        ),
        (
            csv_text(["1,2,3,1,0,0,0,0"], _header(*HAND, "time")),
            r"column 8 'time' must be the first column",
        ),
        (csv_text(["1,2,3,1,0,0,0"], _header(*[c[5:] for c in HAND])), r"unknown column 1 'x'"),
        (
            csv_text(["1,2,3,1,0,0,0"], _header(*[c[4:] for c in HAND])),
            r"no body name",
        ),
        (csv_text(["1"], "time"), r"line 1: the header names no body columns"),
        (
            csv_text(["0,1,2,3,1,0,0,0", "0.1,1,2,oops,1,0,0,0"], comments="# c\n"),
            r"line 4: column 'hand.z': cannot read 'oops' as a number",
        ),
        (
            csv_text(["0,1,2,3,1,0,0,0", "0.1,1,2,3,1.1,0,0,0"]),
            r"body 'hand': line 3: the quaternion .* has norm 1.1; expected a unit quaternion",
        ),
        (csv_text(["0,1,2,3,0,0,0,0"]), r"body 'hand': line 2: the quaternion .* has norm 0;"),
        (csv_text(["0,1,2,3,1,0,0"]), r"line 2: the row has 7 cells; the header has 8"),
        (csv_text([",1,2,3,1,0,0,0"]), r"line 2: time '' is not a finite number"),
        (csv_text(["0,1,2,3,inf,0,0,0"]), r"line 2: column 'hand.qw': 'inf' is not a finite"),
        (csv_text(["0,1,2,3,1e200,1e200,0,0"]), r"the quaternion .* has norm inf"),
        (csv_text(["0,1,1e999,3,1,0,0,0"]), r"line 2: column 'hand.y': '1e999' is not a finite"),
        (csv_text(["0,,2,3,1,0,0,0"]), r"body 'hand': the body is never tracked"),
        (csv_text([]), r"no data rows after the header"),
        ("# only a comment\n\n", r"no header row"),
        ("", r"no header row"),
        ('time,"hand.x\n', r"malformed CSV|lacks column"),
    ],
    ids=[
        "lacks-column",
        "unknown-column",
        "unknown-component",
        "duplicate",
        "time-not-first",
        "no-dot",
        "no-body-name",
        "no-bodies",
        "non-numeric",
        "quaternion-norm",
        "zero-quaternion",
        "cell-count",
        "empty-time",
        "inf-quaternion",
        "huge-quaternion",
        "inf-position",
        "never-tracked",
        "no-rows",
        "only-comments",
        "empty",
        "open-quote",
    ],
)
def test_csv_errors(tmp_path: Path, text: str, expected: str) -> None:
    path = write(tmp_path, "bad.csv", text)
    with pytest.raises(DataError, match=expected) as info:
        read_recording(path)
    assert str(info.value).startswith(str(path))


def test_csv_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(b"time,hand.x\xff\n")
    with pytest.raises(DataError, match="is not UTF-8 text"):
        read_recording(path)


def test_csv_bom_and_crlf(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    text = csv_text(["0,1,2,3,1,0,0,0", "1,1,2,3,1,0,0,0"], comments="# units: cm\n")
    path.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    recording = read_recording(path)
    assert recording.units == "cm"
    assert recording.n_frames == 2


def test_csv_round_trip_awkward_names(tmp_path: Path) -> None:
    names = ["a, b", 'quote"d', "#first", "dots.x.y", "new\nline"]
    recording = Recording.from_arrays({n: rigid_poses(3, seed=i) for i, n in enumerate(names)})
    path = tmp_path / "take.csv"
    write_recording(recording, path)
    assert_same(recording, read_recording(path))
    with pytest.raises(DataError, match="surrounding whitespace"):
        write_recording(Recording.from_arrays({" a": rigid_poses(2)}), tmp_path / "b.csv")


# --- format choice, files, options ---------------------------------------------------------------


def test_unknown_extension(tmp_path: Path) -> None:
    path = write(tmp_path, "take.txt", "x")
    with pytest.raises(DataError, match=r"cannot tell the recording format") as info:
        read_recording(path)
    for expected in ("npz (.npz)", "npy (.npy)", "csv (.csv)"):
        assert expected in str(info.value)


def test_format_override(tmp_path: Path) -> None:
    path = write(tmp_path, "take.txt", csv_text(["0,1,2,3,1,0,0,0"]))
    recording = read_recording(path, format="CSV")
    assert recording.meta["format"] == "csv"
    npz = tmp_path / "take.dat"
    write_recording(recording, npz, format="npz")
    assert read_recording(npz, format="npz").meta["format"] == "npz"
    with pytest.raises(DataError, match=r"unknown recording format 'tsv'; valid formats: npz"):
        read_recording(path, format="tsv")


def test_write_errors(tmp_path: Path) -> None:
    recording = sample_recording()
    with pytest.raises(DataError, match=r"unknown writable recording format 'npy'"):
        write_recording(recording, tmp_path / "x.npy", format="npy")
    with pytest.raises(DataError, match=r"cannot tell the writable recording format"):
        write_recording(recording, tmp_path / "x.npy")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(DataError, match=r"cannot write the file"):
        write_recording(recording, tmp_path / "dir.csv")


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"nope.npz: no such file"):
        read_recording(tmp_path / "nope.npz")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(DataError, match=r"dir.csv: is a directory"):
        read_recording(tmp_path / "dir.csv")


def test_unknown_units_option(tmp_path: Path) -> None:
    path = write(tmp_path, "take.csv", csv_text(["0,1,2,3,1,0,0,0"]))
    with pytest.raises(DataError, match=r"unknown length unit 'ft'; valid: m, cm, mm"):
        read_recording(path, units="ft")


def test_mapping(tmp_path: Path) -> None:
    path = tmp_path / "take.npz"
    write_recording(sample_recording(), path)
    recording = read_recording(path, mapping={"index": "ZF_DIP", "base": "ZF_MCP"})
    assert recording.bodies == ["ZF_MCP", "thumb tip.v2", "ZF_DIP"]
    assert recording.meta["format"] == "npz"
    with pytest.raises(DataError, match=r"take.npz: --map names body 'ZF'"):
        read_recording(path, mapping={"ZF": "x"})


class _FakeFormat(RecordingFormat):
    name = "fake"
    suffixes = (".csv", ".fake")
    description = "test format"
    calls: list[tuple[str, bool, str | None]] = []

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        self.calls.append((path.name, allow_pickle, units))
        return Recording.from_arrays({"a": rigid_poses(2)}, source=path, units=units or "m")

    def sniff(self, path: Path) -> bool:
        return path.read_text().startswith("FAKE")


class _FakeFormatPlugin:
    @kinid.hookimpl
    def register_recording_formats(self, register):
        register(_FakeFormat)


def test_registering_a_format(tmp_path: Path, register_plugin) -> None:
    _FakeFormat.calls.clear()
    register_plugin(_FakeFormatPlugin(), name="fake-format")
    assert recording_formats().get("fake") is _FakeFormat
    with pytest.raises(PluginError, match="recording format 'fake' is already registered"):
        register_plugin(_FakeFormatPlugin(), name="fake-format-again")
    recording = read_recording(write(tmp_path, "t.fake", "x"), units="mm")
    assert recording.meta["format"] == "fake"
    assert _FakeFormat.calls == [("t.fake", False, "mm")]
    assert read_recording(write(tmp_path, "t.csv", "FAKE")).meta["format"] == "fake"
    plain = write(tmp_path, "p.csv", csv_text(["0,1,2,3,1,0,0,0"]))
    assert read_recording(plain).meta["format"] == "csv"


# --- real data ------------------------------------------------------------------------------------


@pytest.mark.skipif(not HAND_POSES.exists(), reason="shared hand data not available")
def test_real_hand_poses() -> None:
    recording = read_recording(HAND_POSES)
    assert len(recording.bodies) == 7
    assert set(recording.bodies) == {
        "ZF_MCP",
        "ZF_PIP2",
        "ZF_PIP1",
        "ZF_DIP",
        "DAU_MCP",
        "DAU_PIP",
        "DAU_DIP",
    }
    assert recording.n_frames == 3000
    assert recording.units == "m"
    assert recording.time is None
    for pose in recording.poses.values():
        assert pose.dtype == np.float64
        assert np.isfinite(pose).all()
        assert np.abs(pose[:, :3, 3]).max() < 2.0  # metres: a hand on a testbench
    assert recording.missing_fraction() == 0.0


# --- robustness (property tests) ------------------------------------------------------------------


def _read_or_data_error(path: Path, **kwargs) -> None:
    try:
        read_recording(path, **kwargs)
    except DataError:
        pass


@settings(max_examples=50, deadline=None)
@given(data=st.binary(max_size=600), suffix=st.sampled_from([".csv", ".npz", ".npy"]))
def test_random_bytes_read_or_raise_data_error(tmp_path_factory, data: bytes, suffix: str) -> None:
    path = tmp_path_factory.mktemp("bytes") / f"take{suffix}"
    path.write_bytes(data)
    _read_or_data_error(path)  # allow_pickle stays False: random bytes are never unpickled


@settings(max_examples=50, deadline=None)
@given(
    edits=st.lists(
        st.tuples(
            st.floats(0, 1, exclude_max=True),
            st.sampled_from(["replace", "insert", "delete"]),
            st.sampled_from(list(',.\n"#-e0123456789 naNxq:') + ["time", "units: km", "\x00"]),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_corrupted_csv_reads_or_raises_data_error(tmp_path_factory, edits) -> None:
    folder = tmp_path_factory.mktemp("csv")
    clean = folder / "clean.csv"
    write_recording(sample_recording(frames=4), clean)
    text = clean.read_text()
    for where, action, piece in edits:
        at = int(where * len(text))
        if action == "replace":
            text = text[:at] + piece + text[at + 1 :]
        elif action == "insert":
            text = text[:at] + piece + text[at:]
        else:
            text = text[:at] + text[at + len(piece) :]
    path = folder / "take.csv"
    path.write_text(text, encoding="utf-8")
    _read_or_data_error(path)


@settings(max_examples=50, deadline=None)
@given(
    flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), max_size=4)
)
def test_corrupted_npz_reads_or_raises_data_error(tmp_path_factory, flips) -> None:
    folder = tmp_path_factory.mktemp("npz")
    path = folder / "take.npz"
    write_recording(sample_recording(frames=4), path)
    data = bytearray(path.read_bytes())
    for where, mask in flips:
        data[int(where * len(data))] ^= mask
    path.write_bytes(bytes(data))
    _read_or_data_error(path)


def test_npz_members_are_plain_npy(tmp_path: Path) -> None:
    path = tmp_path / "take.npz"
    write_recording(sample_recording(frames=3), path)
    with zipfile.ZipFile(path) as archive:
        assert sorted(archive.namelist()) == sorted(
            ["base.npy", "thumb tip.v2.npy", "index.npy", "time.npy", "units.npy"]
        )
    with np.load(path) as data:
        assert str(data["units"]) == "m"


def test_quaternion_helpers_round_trip() -> None:
    rotations = rigid_poses(50, seed=9)[:, :3, :3]
    for rot in rotations:
        quat = np_matrix_to_quat(rot)
        assert quat[0] >= 0
        np.testing.assert_allclose(np_quat_to_matrix(quat), rot, atol=1e-14)


def test_unreadable_file(tmp_path: Path) -> None:
    path = write(tmp_path, "take.csv", csv_text(["0,1,2,3,1,0,0,0"]))
    path.chmod(0)
    try:
        if os.access(path, os.R_OK):
            pytest.skip("running with permissions that ignore file modes (root)")
        with pytest.raises(DataError, match=r"take.csv: cannot read the file: Permission denied"):
            read_recording(path)
    finally:
        path.chmod(0o644)


def test_os_errors_while_reading_become_data_errors(tmp_path: Path, monkeypatch) -> None:
    path = write(tmp_path, "take.csv", csv_text(["0,1,2,3,1,0,0,0"]))

    import kinid.recording.limits as limits

    def refuse(path):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(limits, "read_bounded", refuse)
    monkeypatch.setattr("kinid.recording.formats.table_csv.read_bounded", refuse)
    with pytest.raises(DataError, match=r"take.csv: cannot read the file: Permission denied"):
        read_recording(path)
