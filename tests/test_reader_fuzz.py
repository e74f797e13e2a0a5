"""Every recording reader, fed random and corrupted files, reads a valid recording or refuses.

The readers (npz, npy with ``allow_pickle``, the kinid wide CSV, Motive CSV, knee-testbench CSV
and C3D through ezc3d) get random bytes, truncated files, flipped bytes, shuffled, deleted and
duplicated lines, odd cells (non-numeric, NaN, inf, empty, extra or missing), random pose arrays
and random quaternions. Each file must either read into a recording that passes
:func:`assert_valid` or raise a :class:`kinid.errors.KinidError` that names the file; any other
exception fails the test.

The file builders here (:func:`motive_csv`, :func:`bench_csv`, :func:`clean_file`) are also
used by ``tests/test_corrupt_recordings.py``.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kinid.errors import KinidError
from kinid.geometry import np_matrix_to_quat, np_quat_to_matrix
from kinid.recording.io import read_recording, write_recording
from kinid.recording.recording import ORTHONORMAL_TOLERANCE, Recording

DATA = Path(__file__).resolve().parent / "data"
TINY_C3D = DATA / "tiny.c3d"
TINY_CLUSTERS = DATA / "tiny_clusters.json"

FORMATS = ("npz", "npy", "csv", "motive", "testbench", "c3d")
TEXT_FORMATS = ("csv", "motive", "testbench")
SUFFIX = {"npz": ".npz", "npy": ".npy", "c3d": ".c3d"}  # the CSV formats use .csv
TOKENS = (
    "",
    " ",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "Infinity",
    "1e999",
    "-1e999",
    "1e308",
    "1e-320",
    "0",
    "-0",
    "1",
    "abc",
    "0x10",
    "1_0",
    "--1",
    "1e",
    '"',
    '"1,2"',
    "\x00",
    "time",
    "Frame",
    "Format Version",
)
"""Cell contents that real (or damaged) exports contain."""

FUZZ = settings(max_examples=40, deadline=None)


# --- clean files --------------------------------------------------------------------------------


def rigid_poses(frames: int, seed: int, missing: float = 0.0) -> np.ndarray:
    """``(frames, 4, 4)`` random rigid poses in metres; a ``missing`` share of frames is NaN."""
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (frames, 1, 1))
    for frame in range(frames):
        poses[frame, :3, :3] = np_quat_to_matrix(rng.normal(size=4))
    poses[:, :3, 3] = rng.uniform(-1.5, 1.5, size=(frames, 3))
    if missing:
        drop = rng.random(frames) < missing
        drop[0] = False
        poses[drop] = np.nan
    return poses


def sample_recording(frames: int = 8) -> Recording:
    """Two bodies (one with gaps, one with a space in its name) at 100 Hz."""
    poses = {"base": rigid_poses(frames, 1), "thumb tip": rigid_poses(frames, 2, missing=0.3)}
    return Recording.from_arrays(poses, 0.01 * np.arange(frames))


def _quaternions(pose: np.ndarray, signs: np.ndarray | None) -> np.ndarray:
    """``(m, 4)`` scalar-first quaternions of tracked frames (NaN elsewhere), times ``signs``."""
    quats = np.full((len(pose), 4), np.nan)
    for frame in np.flatnonzero(~np.isnan(pose[:, 0, 0])):
        quats[frame] = np_matrix_to_quat(pose[frame, :3, :3])
    if signs is not None:
        quats *= signs[:, None]
    return quats


def _cell(value: float) -> str:
    return "" if np.isnan(value) else repr(float(value))


def motive_csv(
    poses: dict[str, np.ndarray],
    time: np.ndarray,
    *,
    signs: dict[str, np.ndarray] | None = None,
    total: int | None = None,
) -> str:
    """A Motive 1.23 CSV export (millimetres, quaternions X, Y, Z, W) of poses in metres.

    ``signs`` (body → ``(m,)`` of ±1) flips the stored quaternion per frame; every body also
    gets a ``Mean Marker Error`` column and there is one loose marker, as in real exports.
    """
    frames = len(time)
    info = [
        "Format Version",
        "1.23",
        "Take Name",
        "fuzz",
        "Capture Frame Rate",
        "100.000000",
        "Export Frame Rate",
        "100.000000",
        "Total Exported Frames",
        str(frames if total is None else total),
        "Rotation Type",
        "Quaternion",
        "Length Units",
        "Millimeters",
        "Coordinate Space",
        "Global",
    ]
    types, names, ids, kinds, axes = ["", "Type"], ["", "Name"], ["", "ID"], ["", ""], []
    axes = ["Frame", "Time (Seconds)"]
    for k, name in enumerate(poses):
        types += ["Rigid Body"] * 8
        names += [name] * 8
        ids += [str(k + 1)] * 8
        kinds += ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]
        axes += ["X", "Y", "Z", "W", "X", "Y", "Z", ""]
    types += ["Marker"] * 3
    names += ["Unlabeled 1"] * 3
    ids += ["99"] * 3
    kinds += ["Position"] * 3
    axes += ["X", "Y", "Z"]
    lines = [",".join(info), ""] + [",".join(row) for row in (types, names, ids, kinds, axes)]
    quats = {
        name: _quaternions(pose, None if signs is None else signs.get(name))
        for name, pose in poses.items()
    }
    for frame in range(frames):
        row = [str(frame), repr(float(time[frame]))]
        for name, pose in poses.items():
            w, x, y, z = quats[name][frame]
            row += [_cell(v) for v in (x, y, z, w)]
            row += [_cell(v * 1e3) for v in pose[frame, :3, 3]]
            row += ["" if np.isnan(w) else "0.0001"]
        row += ["1.0", "2.0", "3.0"]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def bench_csv(
    poses: dict[str, np.ndarray], time: np.ndarray, *, signs: dict[str, np.ndarray] | None = None
) -> str:
    """A knee-testbench CSV (metres, quaternions scalar first, ``NaN`` where not tracked)."""
    header = "".join(f'"{name}",,,,,,,' for name in poses) + '"time",'
    quats = {
        name: _quaternions(pose, None if signs is None else signs.get(name))
        for name, pose in poses.items()
    }
    lines = [header]
    for frame in range(len(time)):
        row = []
        for name, pose in poses.items():
            values = list(pose[frame, :3, 3]) + list(quats[name][frame])
            row += ["NaN" if np.isnan(v) else repr(float(v)) for v in values]
        lines.append(",".join(row) + f",{float(time[frame])!r},")
    return "\n".join(lines) + "\n"


def clean_file(fmt: str, folder: Path, recording: Recording | None = None) -> Path:
    """A valid file of format ``fmt`` in ``folder`` (C3D: the shipped tiny file + sidecar)."""
    if fmt == "c3d":
        path = folder / "take.c3d"
        shutil.copy(TINY_C3D, path)
        shutil.copy(TINY_CLUSTERS, folder / "take_clusters.json")
        return path
    recording = sample_recording() if recording is None else recording
    path = folder / f"take{SUFFIX.get(fmt, '.csv')}"
    if fmt in ("npz", "csv"):
        write_recording(recording, path, format=fmt)
    elif fmt == "npy":
        np.save(path, {**recording.poses, "time": recording.time}, allow_pickle=True)
    elif fmt == "motive":
        path.write_text(motive_csv(recording.poses, recording.time), encoding="utf-8")
    else:
        path.write_text(bench_csv(recording.poses, recording.time), encoding="utf-8")
    return path


_CLEAN: dict[str, bytes] = {}


def clean_bytes(fmt: str) -> bytes:
    """The bytes of :func:`clean_file` (made once per format)."""
    if fmt not in _CLEAN:
        with tempfile.TemporaryDirectory() as folder:
            _CLEAN[fmt] = clean_file(fmt, Path(folder)).read_bytes()
    return _CLEAN[fmt]


# --- reading --------------------------------------------------------------------------------------


def assert_valid(recording: Recording) -> None:
    """What every reader promises of a recording it returns."""
    assert isinstance(recording, Recording)
    assert recording.bodies and all(isinstance(name, str) for name in recording.bodies)
    frames = recording.n_frames
    assert frames >= 1
    for name, pose in recording.poses.items():
        assert pose.dtype == np.float64 and pose.shape == (frames, 4, 4), name
        missing = np.isnan(pose).any(axis=(1, 2))
        assert not missing.all(), name
        assert np.isnan(pose[missing]).all(), name
        good = pose[~missing]
        assert np.isfinite(good).all(), name
        np.testing.assert_array_equal(
            good[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(good), 4))
        )
        rot = good[:, :3, :3]
        gram = np.einsum("mji,mjk->mik", rot, rot) - np.eye(3)
        assert np.abs(gram).max(initial=0.0) <= ORTHONORMAL_TOLERANCE, name
        assert (np.linalg.det(rot) > 0).all(), name
    if recording.time is not None:
        assert recording.time.dtype == np.float64 and recording.time.shape == (frames,)
        assert np.isfinite(recording.time).all()
        assert (np.diff(recording.time) > 0).all()
    assert isinstance(recording.summary(), str)
    assert 0.0 <= recording.missing_fraction() < 1.0


def read_or_refuse(path: Path, fmt: str) -> Recording | None:
    """The recording read from ``path``, or None where a KinidError naming the file says why."""
    try:
        recording = read_recording(path, format=fmt, allow_pickle=True)
    except KinidError as exc:
        assert str(path) in str(exc) or path.stem in str(exc), str(exc)
        return None
    assert_valid(recording)
    return recording


@contextmanager
def folder_for(fmt: str) -> Iterator[Path]:
    """A fresh folder; for C3D it holds the cluster sidecar, so the markers get past the labels."""
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        if fmt == "c3d":
            shutil.copy(TINY_CLUSTERS, folder / "take_clusters.json")
        yield folder


def read_bytes_as(fmt: str, data: bytes) -> Recording | None:
    with folder_for(fmt) as folder:
        path = folder / f"take{SUFFIX.get(fmt, '.csv')}"
        path.write_bytes(data)
        return read_or_refuse(path, fmt)


# --- the clean files read -------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
def test_clean_files_read(fmt: str) -> None:
    if fmt == "c3d":
        pytest.importorskip("ezc3d")  # elsewhere its absence is just one more DataError
    recording = read_bytes_as(fmt, clean_bytes(fmt))
    assert recording is not None and recording.meta["format"] == fmt


# --- random and damaged bytes ---------------------------------------------------------------------

PREFIXES = (
    b"",
    b"PK\x03\x04",
    b"\x93NUMPY\x01\x00",
    b"\x80\x04\x95",
    b"Format Version,1.23,Rotation Type,Quaternion,Length Units,Millimeters\n\n",
    b'"base",,,,,,,"time",\n',
    b"time,a.x,a.y,a.z,a.qw,a.qx,a.qy,a.qz\n",
)


@FUZZ
@given(
    fmt=st.sampled_from(FORMATS),
    prefix=st.sampled_from(PREFIXES),
    data=st.binary(max_size=700),
)
def test_random_bytes(fmt: str, prefix: bytes, data: bytes) -> None:
    read_bytes_as(fmt, prefix + data)


@FUZZ
@given(fmt=st.sampled_from(FORMATS), cut=st.floats(0.0, 1.0, exclude_max=True))
def test_truncated_files(fmt: str, cut: float) -> None:
    data = clean_bytes(fmt)
    read_bytes_as(fmt, data[: int(cut * len(data))])


@settings(max_examples=60, deadline=None)
@given(
    fmt=st.sampled_from(FORMATS),
    flips=st.lists(
        st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(1, 255)),
        min_size=1,
        max_size=4,
    ),
    head=st.booleans(),
)
def test_flipped_bytes(fmt: str, flips: list[tuple[float, int]], head: bool) -> None:
    data = bytearray(clean_bytes(fmt))
    span = min(len(data), 1536) if head else len(data)  # the header and parameters, or anywhere
    for where, mask in flips:
        data[int(where * span)] ^= mask
    read_bytes_as(fmt, bytes(data))


@FUZZ
@given(
    fmt=st.sampled_from(("c3d",)),
    writes=st.lists(
        st.tuples(
            st.integers(0, 1535), st.sampled_from([0, 1, 2, 3, 4, 7, 8, 80, 127, 128, 200, 255])
        ),
        min_size=1,
        max_size=3,
    ),
)
def test_c3d_header_and_parameter_bytes(fmt: str, writes: list[tuple[int, int]]) -> None:
    # Counts, types, dimensions and offsets set to edge values (ezc3d crashed on several).
    data = bytearray(clean_bytes(fmt))
    for where, value in writes:
        data[where] = value
    read_bytes_as(fmt, bytes(data))


# --- damaged text ---------------------------------------------------------------------------------

LINE_EDITS = st.lists(
    st.tuples(
        st.sampled_from(["delete", "duplicate", "swap", "blank", "shuffle"]),
        st.floats(0.0, 1.0, exclude_max=True),
        st.floats(0.0, 1.0, exclude_max=True),
    ),
    min_size=1,
    max_size=4,
)


def edit_lines(text: str, edits: list[tuple[str, float, float]], seed: int = 0) -> str:
    lines = text.splitlines()
    for action, a, b in edits:
        if not lines:
            break
        i, j = int(a * len(lines)), int(b * len(lines))
        if action == "delete":
            del lines[i]
        elif action == "duplicate":
            lines.insert(i, lines[i])
        elif action == "swap":
            lines[i], lines[j] = lines[j], lines[i]
        elif action == "blank":
            lines.insert(i, "")
        else:
            order = np.random.default_rng(seed + i).permutation(len(lines))
            lines = [lines[k] for k in order]
    return "\n".join(lines) + "\n"


@FUZZ
@given(fmt=st.sampled_from(TEXT_FORMATS), edits=LINE_EDITS)
def test_line_edits(fmt: str, edits: list[tuple[str, float, float]]) -> None:
    text = clean_bytes(fmt).decode("utf-8")
    read_bytes_as(fmt, edit_lines(text, edits).encode("utf-8"))


CELL_EDITS = st.lists(
    st.tuples(
        st.sampled_from(["replace", "delete", "insert"]),
        st.floats(0.0, 1.0, exclude_max=True),
        st.floats(0.0, 1.0, exclude_max=True),
        st.sampled_from(TOKENS),
    ),
    min_size=1,
    max_size=5,
)


def edit_cells(text: str, edits: list[tuple[str, float, float, str]], data_only: bool) -> str:
    """Replace, delete or insert comma-separated cells (of data rows only, if ``data_only``)."""
    lines = text.splitlines()
    first = next(
        (k + 1 for k, line in enumerate(lines) if line.startswith(("Frame,", "time", '"base"'))),
        0,
    )
    for action, a, b, token in edits:
        rows = range(first if data_only else 0, len(lines))
        if not rows:
            break
        i = rows[int(a * len(rows))]
        cells = lines[i].split(",")
        j = int(b * len(cells))
        if action == "replace":
            cells[j] = token
        elif action == "delete":
            del cells[j]
        else:
            cells.insert(j, token)
        lines[i] = ",".join(cells)
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None)
@given(fmt=st.sampled_from(TEXT_FORMATS), edits=CELL_EDITS, data_only=st.booleans())
def test_cell_edits(fmt: str, edits: list[tuple[str, float, float, str]], data_only: bool) -> None:
    text = clean_bytes(fmt).decode("utf-8")
    read_bytes_as(fmt, edit_cells(text, edits, data_only).encode("utf-8"))


# --- random content -------------------------------------------------------------------------------

ODD_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e-300, 1e300, np.nan]),
)


def _damage_pose(pose: np.ndarray, how: str, frame: int, value: float) -> None:
    if how == "entry":
        pose[frame, frame % 4, (frame * 7) % 4] = value
    elif how == "scale":
        pose[frame, :3, :3] *= value
    elif how == "reflect":
        pose[frame, :3, 0] *= -1.0
    elif how == "zero":
        pose[frame, :3, :3] = 0.0
    elif how == "shear":
        pose[frame, 0, :3] += value * pose[frame, 1, :3]
    elif how == "position":
        pose[frame, :3, 3] = value


@FUZZ
@given(
    fmt=st.sampled_from(("npz", "npy")),
    damage=st.lists(
        st.tuples(
            st.sampled_from(["entry", "scale", "reflect", "zero", "shear", "position"]),
            st.integers(0, 7),
            ODD_FLOATS,
        ),
        max_size=3,
    ),
    time=st.one_of(st.none(), st.lists(ODD_FLOATS, min_size=8, max_size=8)),
    dtype=st.sampled_from(["float64", "float32", "int64"]),
)
def test_damaged_pose_arrays(fmt: str, damage, time, dtype: str) -> None:
    # Non-orthonormal rotations, reflections, zero matrices, NaN/inf/huge entries, odd times.
    poses = {"a": rigid_poses(8, 3), "b": rigid_poses(8, 4, missing=0.4)}
    for how, frame, value in damage:
        with np.errstate(all="ignore"):
            _damage_pose(poses["a"], how, frame, value)
    with np.errstate(all="ignore"):
        arrays = {name: pose.astype(dtype) for name, pose in poses.items()}
    if time is not None:
        arrays["time"] = np.array(time)
    with folder_for(fmt) as folder:
        path = folder / f"take.{fmt}"
        if fmt == "npz":
            np.savez(path, **arrays)
        else:
            np.save(path, arrays, allow_pickle=True)
        read_or_refuse(path, fmt)


QUATERNIONS = st.one_of(
    st.tuples(ODD_FLOATS, ODD_FLOATS, ODD_FLOATS, ODD_FLOATS),
    st.sampled_from([(0.0, 0.0, 0.0, 0.0), (1e-9, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5)]),
    st.tuples(*[st.floats(-1.0, 1.0)] * 4),
)


@FUZZ
@given(
    fmt=st.sampled_from(TEXT_FORMATS),
    quats=st.lists(st.tuples(st.integers(0, 7), QUATERNIONS), min_size=1, max_size=3),
)
def test_random_quaternions(fmt: str, quats) -> None:
    # Zero, tiny, huge, non-unit and non-finite quaternions: refused, or read as the rotation
    # of the normalised quaternion.
    recording = sample_recording()
    text = clean_bytes(fmt).decode("utf-8")
    lines = text.splitlines()
    first = {"csv": 3, "motive": 7, "testbench": 1}[fmt]
    start = {"csv": 4, "motive": 2, "testbench": 3}[fmt]  # base's quaternion cells
    order = {"csv": [0, 1, 2, 3], "motive": [3, 0, 1, 2], "testbench": [0, 1, 2, 3]}[fmt]
    wanted: dict[int, np.ndarray] = {}
    for frame, quat in quats:
        cells = lines[first + frame].split(",")
        for k, position in enumerate(order):  # write (w, x, y, z) in the file's order
            cells[start + position] = repr(float(quat[k]))
        lines[first + frame] = ",".join(cells)
        wanted[frame] = np.array(quat, dtype=np.float64)
    read = read_bytes_as(fmt, ("\n".join(lines) + "\n").encode("utf-8"))
    if read is None:
        return
    for frame, quat in wanted.items():
        if np.isnan(quat).any():  # a NaN cell: not tracked in that frame
            assert np.isnan(read.poses["base"][frame]).all()
            continue
        with np.errstate(all="ignore"):
            norm = np.linalg.norm(quat)
        assert abs(norm - 1.0) <= 1e-2, (frame, quat)
        np.testing.assert_allclose(
            read.poses["base"][frame, :3, :3], np_quat_to_matrix(quat), atol=1e-12
        )
    np.testing.assert_allclose(read.poses["thumb tip"], recording.poses["thumb tip"], atol=1e-9)
