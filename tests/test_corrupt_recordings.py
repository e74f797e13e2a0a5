"""Recordings that are wrong the way real motion-capture data is wrong.

Quaternion sign flips, duplicated and out-of-order time stamps, jittered and gapped sampling,
long dropouts, and the specific damaged files (empty, header only, zero quaternions, infinite
cells, non-orthonormal rotations) each reader must read correctly or refuse with a DataError
naming the file, the body and the line or frame.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from kinid.errors import DataError
from kinid.geometry import np_matrix_to_quat
from kinid.recording.formats.kinid_csv import CSV_COMPONENTS
from kinid.recording.io import read_recording, write_recording
from kinid.recording.recording import SAMPLING_TOLERANCE, Recording

from .conftest import SHARED_DATA
from .test_reader_fuzz import (
    TINY_C3D,
    bench_csv,
    motive_csv,
    rigid_poses,
    sample_recording,
)

KNEE_FILE = SHARED_DATA / "knee_testbench" / "pros_th_2.csv"
MOTIVE_TAKE = SHARED_DATA / "hand_testbench" / "motive_take_2021-12-06.csv"


def wide_csv(
    poses: dict[str, np.ndarray], time: np.ndarray, *, signs: dict[str, np.ndarray] | None = None
) -> str:
    """The kinid wide CSV of poses in metres, the quaternion of frame k stored times signs[k]."""
    header = ["time"] + [f"{name}.{c}" for name in poses for c in CSV_COMPONENTS]
    lines = ["# units: m", ",".join(header)]
    for frame in range(len(time)):
        row = [repr(float(time[frame]))]
        for name, pose in poses.items():
            if np.isnan(pose[frame]).any():
                row += [""] * 7
                continue
            quat = np_matrix_to_quat(pose[frame, :3, :3])
            if signs is not None:
                quat = quat * signs[name][frame]
            row += [repr(float(v)) for v in [*pose[frame, :3, 3], *quat]]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


WRITERS = {"csv": wide_csv, "motive": motive_csv, "testbench": bench_csv}


def write_text(tmp_path: Path, fmt: str, text: str, name: str = "take.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def recording_file(tmp_path: Path, fmt: str, recording: Recording, name: str = "take") -> Path:
    """``recording`` written in ``fmt`` (npz, npy, csv, motive, testbench)."""
    if fmt in ("npz", "npy"):
        path = tmp_path / f"{name}.{fmt}"
        arrays = {**recording.poses, "time": recording.time}
        if fmt == "npz":
            np.savez(path, **arrays)
        else:
            np.save(path, arrays, allow_pickle=True)
        return path
    return write_text(tmp_path, fmt, WRITERS[fmt](recording.poses, recording.time), f"{name}.csv")


def read(path: Path, fmt: str) -> Recording:
    return read_recording(path, format=fmt, allow_pickle=True)


# --- quaternion sign flips ----------------------------------------------------------------------


def _half_turns(frames: int) -> np.ndarray:
    """Poses that include 180-degree turns (w = 0), where q and -q differ in every component."""
    poses = rigid_poses(frames, 11)
    poses[::5, :3, :3] = np.diag([1.0, -1.0, -1.0])  # half turn about x
    poses[1::5, :3, :3] = np.diag([-1.0, -1.0, 1.0])  # about z
    return poses


@pytest.mark.parametrize("fmt", ["csv", "motive", "testbench"])
def test_quaternion_sign_flips_give_identical_poses(tmp_path: Path, fmt: str) -> None:
    # q and -q are one rotation; exporters flip the sign freely (the knee files do, Motive
    # keeps it continuous). Flipped at random per frame and body, the poses must be bit-equal.
    # (npz and npy store matrices, no quaternions.)
    frames = 40
    poses = {"a": _half_turns(frames), "b": rigid_poses(frames, 12, missing=0.2)}
    time = 0.01 * np.arange(frames)
    rng = np.random.default_rng(5)
    signs = {name: rng.choice([-1.0, 1.0], size=frames) for name in poses}
    assert (signs["a"] < 0).any() and (signs["a"] > 0).any()
    plain = write_text(tmp_path, fmt, WRITERS[fmt](poses, time), "plain.csv")
    flipped = write_text(tmp_path, fmt, WRITERS[fmt](poses, time, signs=signs), "flipped.csv")
    assert plain.read_text() != flipped.read_text()
    a, b = read(plain, fmt), read(flipped, fmt)
    for name in poses:
        np.testing.assert_array_equal(a.poses[name], b.poses[name])
        np.testing.assert_allclose(a.poses[name], poses[name], rtol=0, atol=1e-12)


# --- duplicated and out-of-order time stamps ------------------------------------------------------


def _duplicated(frames: list[int]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Poses and times of 6 distinct frames, repeating the given source frames in place."""
    base = {"a": rigid_poses(6, 21), "b": rigid_poses(6, 22)}
    base["b"][2] = np.nan  # a missing frame repeated is still a duplicate
    order = np.array(frames)
    return {name: pose[order] for name, pose in base.items()}, 0.01 * order


def test_exact_duplicate_frames_are_dropped_and_counted() -> None:
    order = [0, 1, 1, 2, 2, 2, 3, 4, 5, 5]
    poses, time = _duplicated(order)
    recording = Recording.from_arrays(poses, time, units="mm", meta={"x": 1})
    assert recording.n_frames == 6
    assert recording.meta == {"x": 1, "dropped_duplicate_frames": 4}
    np.testing.assert_array_equal(recording.time, 0.01 * np.arange(6))
    unique = [0, 1, 3, 6, 7, 8]  # the first of each run
    for name, pose in poses.items():
        expected = pose[unique].copy()
        expected[:, :3, 3] *= 1e-3
        np.testing.assert_array_equal(recording.poses[name], expected)
    assert ", 4 duplicate frames dropped, " in recording.summary()
    assert recording.summary().startswith("6 frames, 2 bodies (a, b), 100 Hz, 4 duplicate")


def test_no_duplicates_nothing_dropped() -> None:
    poses, time = _duplicated([0, 1, 2, 3, 4, 5])
    recording = Recording.from_arrays(poses, time)
    assert recording.n_frames == 6 and "dropped_duplicate_frames" not in recording.meta
    assert "duplicate" not in recording.summary()
    assert Recording.from_arrays(poses).n_frames == 6  # without time nothing is compared


def test_repeated_time_with_a_different_pose_is_an_error() -> None:
    poses, time = _duplicated([0, 1, 2, 3, 3, 4])
    poses["a"][4, 0, 3] += 1e-9  # body a moved: not a duplicate
    with pytest.raises(DataError) as info:
        Recording.from_arrays(poses, time, source="take.csv")
    message = str(info.value)
    assert message.startswith("take.csv: body 'a': frame 4: time 0.03 s repeats frame 3's")
    assert "different pose" in message
    assert info.value.body == "a" and info.value.path == Path("take.csv")


def test_repeated_time_tracked_then_lost_is_an_error() -> None:
    poses, time = _duplicated([0, 1, 2, 3, 3, 4])
    poses["b"][4] = np.nan
    with pytest.raises(DataError, match=r"body 'b': frame 4: time 0.03 s repeats") as info:
        Recording.from_arrays(poses, time)
    assert info.value.body == "b"


def test_time_going_backwards_is_an_error() -> None:
    poses, time = _duplicated([0, 1, 3, 2, 4, 5])
    with pytest.raises(DataError) as info:
        Recording.from_arrays(poses, time, source="take.npz")
    assert str(info.value) == (
        "take.npz: frame 3: time 0.02 s is earlier than 0.03 s at frame 2; time stamps must "
        "increase (frames out of order?)"
    )
    assert info.value.body is None


def test_the_first_offending_frame_is_named() -> None:
    poses, time = _duplicated([0, 1, 1, 2, 3, 2, 4])
    poses["a"][2, 0, 3] += 1.0  # frame 2 clashes with frame 1; frame 5 goes back later
    with pytest.raises(DataError, match=r"frame 2: time 0.01 s repeats frame 1's"):
        Recording.from_arrays(poses, time)
    poses, time = _duplicated([0, 2, 1, 3, 3, 4])
    poses["a"][4, 0, 3] += 1.0  # frame 2 goes back before frame 4 clashes
    with pytest.raises(DataError, match=r"frame 2: time 0.01 s is earlier than 0.02 s"):
        Recording.from_arrays(poses, time)


@pytest.mark.parametrize("fmt", ["csv", "testbench", "motive", "npz", "npy"])
def test_readers_drop_a_duplicated_row(tmp_path: Path, fmt: str) -> None:
    recording = sample_recording(frames=8)
    order = [0, 1, 2, 3, 3, 4, 5, 6, 7]  # frame 3 written twice, as an exporter hiccup does
    doubled = Recording({n: p[order] for n, p in recording.poses.items()}, recording.time[order])
    if fmt == "motive":  # Motive's header counts the rows: make it count the repeat too
        path = write_text(tmp_path, fmt, motive_csv(doubled.poses, doubled.time, total=9))
    else:
        path = recording_file(tmp_path, fmt, doubled)
    read_back = read(path, fmt)
    assert read_back.n_frames == 8 and read_back.meta["dropped_duplicate_frames"] == 1
    np.testing.assert_allclose(read_back.time, recording.time)
    for name in recording.bodies:
        np.testing.assert_allclose(read_back.poses[name], recording.poses[name], atol=1e-9)


@pytest.mark.parametrize("fmt", ["csv", "testbench", "motive", "npz"])
def test_readers_refuse_swapped_rows(tmp_path: Path, fmt: str) -> None:
    recording = sample_recording(frames=8)
    order = [0, 1, 2, 4, 3, 5, 6, 7]
    swapped = Recording({n: p[order] for n, p in recording.poses.items()}, recording.time[order])
    path = recording_file(tmp_path, fmt, swapped)
    with pytest.raises(DataError, match=r"frame 4: time 0.03 s is earlier than 0.04 s at frame 3"):
        read(path, fmt)


# --- non-uniform sampling -------------------------------------------------------------------------


def _timed(time: np.ndarray) -> Recording:
    return Recording.from_arrays({"a": rigid_poses(len(time), 31)}, time)


def test_jittered_time_stamps() -> None:
    rng = np.random.default_rng(3)
    time = 0.01 * np.arange(300) + rng.uniform(-0.003, 0.003, size=300)
    recording = _timed(time)
    assert recording.rate() == pytest.approx(100.0, rel=0.02)
    sampling = recording.sampling()
    assert sampling is not None and not sampling.uniform
    steps = np.diff(time)
    assert sampling.irregular_fraction == pytest.approx(
        np.mean(np.abs(steps - np.median(steps)) > SAMPLING_TOLERANCE * np.median(steps))
    )
    assert 0.3 < sampling.irregular_fraction < 0.9
    assert sampling.min_step == pytest.approx(steps.min())
    assert sampling.max_step == pytest.approx(steps.max())
    summary = recording.summary()
    assert f"(non-uniform sampling: {100 * sampling.irregular_fraction:.1f} % of steps" in summary
    assert f"max/min step {sampling.step_ratio:.3g})" in summary


def test_small_jitter_is_uniform() -> None:
    rng = np.random.default_rng(4)
    time = 0.01 * np.arange(300) + rng.uniform(-2e-4, 2e-4, size=300)  # ±4 % of a step at most
    recording = _timed(time)
    assert recording.sampling().uniform
    assert recording.rate() == pytest.approx(100.0, rel=5e-3)
    assert "non-uniform" not in recording.summary()


def test_gaps_in_time() -> None:
    # 100 Hz with 30 frames (0.3 s) cut out and a second stretch at 50 Hz: the rate is the
    # median's, not the mean's (which the gap and the slow stretch would pull to ~80 Hz).
    time = np.concatenate(
        [0.01 * np.arange(50), 0.8 + 0.01 * np.arange(50), 1.5 + 0.02 * np.arange(20)]
    )
    recording = _timed(time)
    assert recording.rate() == pytest.approx(100.0)
    assert (len(time) - 1) / (time[-1] - time[0]) < 85.0
    sampling = recording.sampling()
    assert sampling.max_step == pytest.approx(0.31)
    assert sampling.step_ratio == pytest.approx(31.0)
    assert sampling.irregular_fraction == pytest.approx(21 / 119)
    assert "(non-uniform sampling: 17.6 % of steps off the median by > 10 %, max/min step 31)" in (
        recording.summary()
    )


def test_sampling_without_time() -> None:
    recording = Recording.from_arrays({"a": rigid_poses(3, 1)})
    assert recording.sampling() is None and recording.rate() is None
    single = Recording.from_arrays({"a": rigid_poses(1, 1)}, [0.5])
    assert single.sampling() is None and "rate unknown" in single.summary()


@pytest.mark.skipif(not KNEE_FILE.exists(), reason="shared knee data missing")
def test_real_knee_sampling_is_flagged_non_uniform() -> None:
    # The testbench logs at ~60 Hz with steps from 15 to 33 ms (a frame now and then late).
    recording = read_recording(KNEE_FILE)
    sampling = recording.sampling()
    assert not sampling.uniform and 0.05 < sampling.irregular_fraction < 0.2
    assert sampling.step_ratio > 2.0
    assert "59.88 Hz (non-uniform sampling: " in recording.summary()


@pytest.mark.skipif(not MOTIVE_TAKE.exists(), reason="shared hand data missing")
def test_real_motive_sampling_is_uniform() -> None:
    recording = read_recording(MOTIVE_TAKE)
    assert recording.sampling().uniform and "non-uniform" not in recording.summary()


# --- dropouts -------------------------------------------------------------------------------------


def _dropouts(frames: int = 200) -> Recording:
    """Body ``lost`` missing for 60 % of the take in one stretch; 30 % of all entries NaN."""
    rng = np.random.default_rng(8)
    poses = {name: rigid_poses(frames, seed) for seed, name in enumerate(["a", "b c", "lost"])}
    poses["lost"][30:150] = np.nan
    for name in ("a", "b c"):
        poses[name][rng.random(frames) < 0.15] = np.nan
    return Recording.from_arrays(poses, 0.01 * np.arange(frames))


@pytest.mark.parametrize("fmt", ["npz", "npy", "csv", "motive", "testbench"])
def test_long_dropouts_read_fine(tmp_path: Path, fmt: str) -> None:
    recording = _dropouts()
    assert 0.25 < recording.missing_fraction() < 0.35
    read_back = read(recording_file(tmp_path, fmt, recording), fmt)
    assert read_back.bodies == recording.bodies
    assert read_back.missing_fraction() == pytest.approx(recording.missing_fraction())
    for name in recording.bodies:
        np.testing.assert_array_equal(read_back.tracked()[name], recording.tracked()[name])
        np.testing.assert_allclose(read_back.poses[name], recording.poses[name], atol=1e-9)
    assert not read_back.tracked()["lost"][30:150].any()


@pytest.mark.parametrize("fmt", ["npz", "npy", "csv"])
def test_a_body_never_tracked_is_an_error(tmp_path: Path, fmt: str) -> None:
    # Formats holding exactly the bodies asked for refuse an all-NaN body, naming it ...
    recording = _dropouts(20)
    recording.poses["lost"][:] = np.nan
    path = recording_file(tmp_path, fmt, recording)
    with pytest.raises(DataError, match=r"body 'lost': the body is never tracked") as info:
        read(path, fmt)
    assert info.value.body == "lost" and info.value.path == path


@pytest.mark.parametrize("fmt", ["motive", "testbench"])
def test_a_body_never_tracked_is_listed_by_export_readers(tmp_path: Path, fmt: str) -> None:
    # ... while the Motive and testbench exports list every rigid body defined in the take,
    # tracked or not: those leave it out and list it (the C3D reader does the same).
    recording = _dropouts(20)
    recording.poses["lost"][:] = np.nan
    read_back = read(recording_file(tmp_path, fmt, recording), fmt)
    assert read_back.bodies == ["a", "b c"]
    assert read_back.meta["untracked_bodies"] == ["lost"]
    for name in recording.poses:
        recording.poses[name][:] = np.nan
    with pytest.raises(DataError, match="is tracked in any frame"):
        read(recording_file(tmp_path, fmt, recording, name="none"), fmt)


# --- specific damaged files -----------------------------------------------------------------------

HEADER_ONLY = {
    "csv": ("time,a.x,a.y,a.z,a.qw,a.qx,a.qy,a.qz\n", "no data rows after the header"),
    "testbench": ('"a",,,,,,,"time",\n', "no data rows after the header"),
}


@pytest.mark.parametrize("fmt", ["npz", "npy", "csv", "motive", "testbench", "c3d"])
def test_empty_files(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / f"empty.{fmt if fmt in ('npz', 'npy', 'c3d') else 'csv'}"
    path.write_bytes(b"")
    with pytest.raises(DataError) as info:
        read(path, fmt)
    assert str(info.value).startswith(f"{path}: ")
    assert info.value.path == path


@pytest.mark.parametrize("fmt", ["csv", "testbench", "motive"])
def test_header_only_files(tmp_path: Path, fmt: str) -> None:
    if fmt == "motive":
        text = motive_csv({"a": rigid_poses(1, 1)}, np.zeros(1), total=0)
        text = "".join(text.splitlines(keepends=True)[:7])  # up to the Frame row
        expected = "no data rows after the 'Frame' header row"
    else:
        text, expected = HEADER_ONLY[fmt]
    path = write_text(tmp_path, fmt, text)
    with pytest.raises(DataError, match=expected) as info:
        read(path, fmt)
    assert info.value.path == path


@pytest.mark.parametrize("fmt", ["npz", "npy"])
def test_archive_with_time_only(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / f"t.{fmt}"
    arrays = {"time": np.arange(3.0), "units": np.array("mm")}
    if fmt == "npz":
        np.savez(path, **arrays)
    else:
        np.save(path, arrays, allow_pickle=True)
    with pytest.raises(DataError, match="no tracked bodies"):
        read(path, fmt)


def test_c3d_without_frames(tmp_path: Path) -> None:
    pytest.importorskip("ezc3d")
    data = TINY_C3D.read_bytes()
    path = tmp_path / "take.c3d"
    path.write_bytes(data[: 3 * 512])  # header and parameters, no frames
    shutil.copy(TINY_C3D.with_name("tiny_clusters.json"), tmp_path / "take_clusters.json")
    with pytest.raises(DataError, match="the header says 240 frames but the file holds only 0"):
        read(path, "c3d")


# Per reader: the data line index of frame 2, and where body 'base''s w and y cells are.
_CELLS = {"csv": (5, 4, 2), "motive": (10, 5, 7), "testbench": (4, 3, 1)}
_COLUMN = {
    "csv": ("base.qw", "base.y"),
    "motive": ("Rotation W", "Position Y"),
    "testbench": ("base.qw", "base.y"),
}


def _edited(fmt: str, cells: dict[int, str]) -> str:
    recording = sample_recording(frames=5)
    text = WRITERS[fmt](recording.poses, recording.time)
    lines = text.splitlines()
    index = _CELLS[fmt][0] - 1
    row = lines[index].split(",")
    for column, value in cells.items():
        row[column] = value
    lines[index] = ",".join(row)
    return "\n".join(lines) + "\n"


def _quaternion_cells(fmt: str) -> range:
    w = _CELLS[fmt][1]
    return range(w - 3, w + 1) if fmt == "motive" else range(w, w + 4)


@pytest.mark.parametrize("fmt", ["csv", "motive", "testbench"])
def test_zero_quaternion(tmp_path: Path, fmt: str) -> None:
    text = _edited(fmt, dict.fromkeys(_quaternion_cells(fmt), "0"))
    with pytest.raises(DataError, match=rf"line {_CELLS[fmt][0]}: the quaternion .*norm 0") as info:
        read(write_text(tmp_path, fmt, text), fmt)
    assert info.value.body == "base"


@pytest.mark.parametrize("fmt", ["csv", "motive", "testbench"])
@pytest.mark.parametrize("value", ["inf", "-1e999", "Infinity"])
def test_infinite_cells_name_line_and_column(tmp_path: Path, fmt: str, value: str) -> None:
    line, w, y = _CELLS[fmt]
    for column, name in zip((w, y), _COLUMN[fmt], strict=True):
        path = write_text(tmp_path, fmt, _edited(fmt, {column: value}))
        with pytest.raises(DataError) as info:
            read(path, fmt)
        assert f"line {line}: column {name!r}: {value!r} is not a finite number" in str(info.value)
        assert info.value.path == path


@pytest.mark.parametrize("fmt", ["csv", "motive", "testbench"])
def test_nan_cells_mean_not_tracked(tmp_path: Path, fmt: str) -> None:
    line, w, y = _CELLS[fmt]
    nan = "" if fmt == "motive" else "NaN"
    read_back = read(write_text(tmp_path, fmt, _edited(fmt, {y: nan})), fmt)
    assert not read_back.tracked()["base"][2] and read_back.tracked()["base"].sum() == 4


def _scaled(pose: np.ndarray) -> None:
    pose[3, :3, :3] *= 1.2


def _reflected(pose: np.ndarray) -> None:
    pose[4, :3, 0] *= -1.0


def _zero(pose: np.ndarray) -> None:
    pose[1, :3, :3] = 0.0


def _infinite(pose: np.ndarray) -> None:
    pose[2, 0, 1] = np.inf


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (_scaled, r"frame 3: the rotation is not orthonormal"),
        (_reflected, r"frame 4: the rotation .* det = -1"),
        (_zero, r"frame 1: the rotation .* det = 0"),
        (_infinite, r"frame 2: the pose contains infinite values"),
    ],
    ids=["scaled", "reflected", "zero", "inf"],
)
@pytest.mark.parametrize("fmt", ["npz", "npy"])
def test_non_rigid_pose_matrices(tmp_path: Path, fmt: str, change, expected: str) -> None:
    recording = sample_recording(frames=6)
    change(recording.poses["base"])
    with pytest.raises(DataError, match=expected) as info:
        read(recording_file(tmp_path, fmt, recording), fmt)
    assert info.value.body == "base"


def test_nearly_rigid_bottom_row_is_made_exact() -> None:
    poses = rigid_poses(3, 1)
    poses[1, 3, :3] = 1e-9
    poses[2, 3, 3] = 1.0 + 1e-9
    recording = Recording.from_arrays({"a": poses})
    np.testing.assert_array_equal(recording.poses["a"][:, 3], np.tile([0.0, 0, 0, 1], (3, 1)))


def test_overflowing_numbers_are_data_errors() -> None:
    huge = [[[10**400] * 4] * 4]
    with pytest.raises(DataError, match="not numeric"):
        Recording.from_arrays({"a": huge})
    with pytest.raises(DataError, match="time is not numeric"):
        Recording.from_arrays({"a": rigid_poses(1, 1)}, [10**400])


def test_npy_ragged_and_invalid_text_entries(tmp_path: Path) -> None:
    path = tmp_path / "t.npy"
    np.save(path, {"a": [[1.0], [1.0, 2.0]]}, allow_pickle=True)
    with pytest.raises(DataError, match=r"entry 'a' is not an array") as info:
        read(path, "npy")
    assert info.value.body == "a"
    path = tmp_path / "u.npz"
    bad = np.frombuffer(np.array([0x110000, 0x6D], dtype="<u4").tobytes(), dtype="<U2")
    np.savez(path, a=rigid_poses(2, 1), units=bad.reshape(()))
    with pytest.raises(DataError, match="key 'units' holds invalid text"):
        read(path, "npz")


def test_npz_time_with_nan_or_inf(tmp_path: Path) -> None:
    for bad in (np.nan, np.inf):
        path = tmp_path / "t.npz"
        np.savez(path, a=rigid_poses(3, 1), time=np.array([0.0, bad, 0.2]))
        with pytest.raises(DataError, match="time contains NaN or infinite values"):
            read(path, "npz")


def test_writer_round_trip_keeps_dropped_count_out_of_the_file(tmp_path: Path) -> None:
    poses, time = _duplicated([0, 1, 1, 2])
    recording = Recording.from_arrays(poses, time)
    path = tmp_path / "out.csv"
    write_recording(recording, path)
    back = read_recording(path)
    assert back.n_frames == 3 and "dropped_duplicate_frames" not in back.meta
