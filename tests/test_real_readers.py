"""The Motive CSV export and knee-testbench CSV readers, on synthetic and on real files."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from kinid.errors import DataError
from kinid.geometry import np_axis_angle_quat
from kinid.plugins.manager import recording_formats
from kinid.recording.format import RecordingFormat
from kinid.recording.formats.motive import read_motive, sniff_motive
from kinid.recording.formats.table_csv import quaternion_poses
from kinid.recording.formats.testbench_csv import read_testbench, sniff_testbench
from kinid.recording.io import read_recording, write_recording
from kinid.recording.recording import Recording

from .conftest import SHARED_DATA

MOTIVE_TAKE = SHARED_DATA / "hand_testbench" / "motive_take_2021-12-06.csv"
KNEE_DIR = SHARED_DATA / "knee_testbench"
KNEE_FILES = ("pros_th_2.csv", "pros_th_3.csv", "pros_n_2.csv", "pros_pld_2.csv")
HAND_BODIES = ["ZF DP", "DAU DP", "DAU MC", "ZF MC"]  # file order; ForceTorque is never tracked

needs_motive = pytest.mark.skipif(not MOTIVE_TAKE.exists(), reason="shared hand data missing")
needs_knee = pytest.mark.skipif(not KNEE_DIR.is_dir(), reason="shared knee data missing")


# --- synthetic files ------------------------------------------------------------------------


def motive_text(
    rows: list[list[str]] | None = None,
    *,
    rotation: str = "Quaternion",
    units: str | None = "Millimeters",
    total: int | None = None,
) -> str:
    """A small Motive 1.23 export: rigid body ``Hand A`` (+ a marker), marker ``M1``."""
    if rows is None:
        rows = [
            ["0", "0.000000", "0", "0", "0.707107", "0.707107", "100", "200", "300"],
            ["1", "0.008333", "", "", "", "", "", "", ""],
            ["2", "0.016667", "0", "0", "0", "1", "1000", "-2000", "0.5"],
        ]
    meta = [
        "Format Version",
        "1.23",
        "Take Name",
        "Synthetic take",
        "Capture Frame Rate",
        "120.000000",
        "Export Frame Rate",
        "120.000000",
        "Capture Start Time",
        "2021-12-06 03.42.36.990 PM",
        "Total Exported Frames",
        str(len(rows) if total is None else total),
        "Rotation Type",
        rotation,
    ]
    if units is not None:
        meta += ["Length Units", units]
    meta += ["Coordinate Space", "Global"]
    rot = ["X", "Y", "Z", "W"] if rotation == "Quaternion" else ["X", "Y", "Z"]
    n_rot = len(rot)
    types = ["", "Type"] + ["Rigid Body"] * (n_rot + 3) + ["Rigid Body Marker"] * 3
    types += ["Marker"] * 3
    names = ["", "Name"] + ["Hand A"] * (n_rot + 3) + ["Hand A:Marker1"] * 3 + ["M1"] * 3
    ids = ["", "ID"] + ["1"] * (n_rot + 6) + ["2"] * 3
    kinds = ["", ""] + ["Rotation"] * n_rot + ["Position"] * 9
    comps = ["Frame", "Time (Seconds)"] + rot + ["X", "Y", "Z"] * 3
    lines = [",".join(meta), ""]
    for row in (types, names, ids, kinds, comps):
        lines.append(",".join(f'"{c}"' if ":" in c else c for c in row))
    width = len(comps)
    for row in rows:  # the marker columns get 1.0
        lines.append(",".join(row + ["1.0"] * (width - len(row))))
    return "\n".join(lines) + "\n"


def bench_text(rows: list[str] | None = None) -> str:
    if rows is None:
        quat = np_axis_angle_quat(np.array([0.0, 0.0, 1.0]), np.pi / 2)  # (w, x, y, z)
        q = ",".join(repr(float(v)) for v in quat)
        rows = [
            "NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,NaN,0,",
            f"0.1,0.2,-1.5,1,0,0,0,0.3,0.4,-1.4,{q},0.0167,",
            "0.1,0.2,-1.5,1,0,0,0,NaN,NaN,NaN,NaN,NaN,NaN,NaN,0.0333,",
        ]
    return '"base",,,,,,,"tool",,,,,,,"time",\n' + "\n".join(rows) + "\n"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_synthetic_motive_file(tmp_path: Path) -> None:
    recording = read_recording(write(tmp_path, "take.csv", motive_text()))
    assert recording.meta["format"] == "motive"
    assert recording.bodies == ["Hand A"]  # markers ignored, the space kept
    assert recording.units == "mm"
    np.testing.assert_allclose(recording.time, [0.0, 0.008333, 0.016667])
    pose = recording.poses["Hand A"]
    # Motive writes X, Y, Z, W: (0, 0, 0.707107, 0.707107) is 90 degrees about z.
    np.testing.assert_allclose(pose[0, :3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
    np.testing.assert_allclose(pose[0, :3, 3], [0.1, 0.2, 0.3])  # millimetres → metres
    assert np.isnan(pose[1]).all()  # empty cells: lost in that frame
    np.testing.assert_allclose(
        pose[2], [[1, 0, 0, 1.0], [0, 1, 0, -2.0], [0, 0, 1, 5e-4], [0] * 3 + [1]]
    )
    assert recording.meta["frame_rate"] == 120.0
    assert recording.meta["format_version"] == "1.23"
    assert recording.meta["take_name"] == "Synthetic take"
    assert recording.meta["capture_start_time"] == "2021-12-06 03.42.36.990 PM"
    assert "untracked_bodies" not in recording.meta
    assert "3 frames, 1 bodies (Hand A), 120 Hz, 33.3 % missing" == recording.summary()


@pytest.mark.parametrize(("units", "scale"), [("Meters", 1.0), ("Centimeters", 0.01)])
def test_motive_length_units(tmp_path: Path, units: str, scale: float) -> None:
    path = write(tmp_path, "take.csv", motive_text(units=units))
    np.testing.assert_allclose(
        read_recording(path).poses["Hand A"][0, :3, 3], np.array([100, 200, 300]) * scale
    )
    overridden = read_recording(path, units="mm")  # units= wins over the header
    np.testing.assert_allclose(overridden.poses["Hand A"][0, :3, 3], [0.1, 0.2, 0.3])


def test_motive_without_length_units_needs_units(tmp_path: Path) -> None:
    path = write(tmp_path, "take.csv", motive_text(units=None))
    with pytest.raises(DataError, match="no 'Length Units'"):
        read_recording(path)
    np.testing.assert_allclose(
        read_recording(path, units="m").poses["Hand A"][0, :3, 3], [100, 200, 300]
    )
    with pytest.raises(DataError, match=r"'Inches'.*Millimeters \(mm\)"):
        read_recording(write(tmp_path, "inch.csv", motive_text(units="Inches")))


def test_motive_euler_rotation_is_refused(tmp_path: Path) -> None:
    rows = [["0", "0.0", "10", "20", "30", "100", "200", "300"]]
    path = write(tmp_path, "euler.csv", motive_text(rows, rotation="XYZ"))
    with pytest.raises(DataError, match="Rotation Type is 'XYZ'; only Quaternion") as info:
        read_recording(path)
    assert info.value.path == path


def test_motive_truncated_files(tmp_path: Path) -> None:
    text = motive_text()
    cut = write(tmp_path, "cut.csv", text[: text.rindex(",1000,")])  # mid-row
    with pytest.raises(DataError, match="line 10: the row has .* cells; the header has 15"):
        read_recording(cut)
    short = write(tmp_path, "short.csv", motive_text(total=5))  # ends on a row boundary
    with pytest.raises(DataError, match="says 5 exported frames but the file has 3 data rows"):
        read_recording(short)
    header_only = write(tmp_path, "header.csv", text[: text.index("\n,Name")])
    with pytest.raises(DataError, match="no 'Frame,Time"):
        read_recording(header_only)


def test_motive_bad_content(tmp_path: Path) -> None:
    bad_number = [["0", "0.0", "0", "0", "0", "1", "1", "two", "3"]]
    with pytest.raises(DataError, match="line 8: column 'Position Y': cannot read 'two'") as info:
        read_recording(write(tmp_path, "num.csv", motive_text(bad_number)))
    assert info.value.body == "Hand A"
    bad_quat = [["0", "0.0", "0", "0", "0", "2", "1", "2", "3"]]
    with pytest.raises(DataError, match="line 8: the quaternion Rotation .* has norm 2"):
        read_recording(write(tmp_path, "quat.csv", motive_text(bad_quat)))
    lost = [["0", "0.0"] + [""] * 7]
    with pytest.raises(DataError, match="no rigid body is tracked in any frame"):
        read_recording(write(tmp_path, "lost.csv", motive_text(lost)))
    no_w = motive_text().replace("Z,W,X", "Z,Q,X", 1)
    with pytest.raises(DataError, match="lacks column.*Rotation W") as info:
        read_recording(write(tmp_path, "now.csv", no_w))
    assert info.value.body == "Hand A"
    markers_only = motive_text().replace("Rigid Body,", "Marker,")
    with pytest.raises(DataError, match="no rigid body columns"):
        read_recording(write(tmp_path, "markers.csv", markers_only))
    with pytest.raises(DataError, match="not a Motive CSV export"):
        read_recording(write(tmp_path, "other.csv", bench_text()), format="motive")


def test_synthetic_testbench_file(tmp_path: Path) -> None:
    recording = read_recording(write(tmp_path, "knee.csv", bench_text()))
    assert recording.meta["format"] == "testbench"
    assert recording.meta["quaternion_order"] == "wxyz"
    assert recording.bodies == ["base", "tool"]
    assert recording.units == "m"
    np.testing.assert_allclose(recording.time, [0.0, 0.0167, 0.0333])
    base, tool = recording.poses["base"], recording.poses["tool"]
    assert np.isnan(base[0]).all() and np.isnan(tool[0]).all() and np.isnan(tool[2]).all()
    np.testing.assert_allclose(
        base[1], [[1, 0, 0, 0.1], [0, 1, 0, 0.2], [0, 0, 1, -1.5], [0, 0, 0, 1]]
    )
    # Scalar first: (cos 45°, 0, 0, sin 45°) is 90 degrees about z.
    np.testing.assert_allclose(tool[1, :3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(tool[1, :3, 3], [0.3, 0.4, -1.4])
    assert read_recording(write(tmp_path, "mm.csv", bench_text()), units="mm").poses["base"][
        1, 0, 3
    ] == pytest.approx(1e-4)


def test_testbench_never_tracked_body_is_listed(tmp_path: Path) -> None:
    nan7 = ",".join(["NaN"] * 7)
    rows = [f"0.1,0.2,-1.5,1,0,0,0,{nan7},0,", f"0.1,0.2,-1.5,1,0,0,0,{nan7},0.0167,"]
    recording = read_recording(write(tmp_path, "knee.csv", bench_text(rows)))
    assert recording.bodies == ["base"]
    assert recording.meta["untracked_bodies"] == ["tool"]
    with pytest.raises(DataError, match="no body is tracked in any frame"):
        read_recording(write(tmp_path, "none.csv", bench_text([f"{nan7},{nan7},0,"])))


def test_testbench_bad_content(tmp_path: Path) -> None:
    good = bench_text()
    truncated = write(tmp_path, "cut.csv", good[: good.rindex("NaN,NaN,NaN,NaN")])
    with pytest.raises(DataError, match="line 4: the row has 11 cells; expected 15"):
        read_recording(truncated)
    cases = {
        "word.csv": (
            good.replace("0.3,0.4", "0.3,abc"),
            "line 3: column 'tool.y': cannot read 'abc'",
        ),
        "time.csv": (
            good.replace(",0.0333,", ",NaN,"),
            "line 4: time 'NaN' is not a finite number",
        ),
        "extra.csv": (good.replace(",0.0333,", ",0.0333,7"), "line 4: unexpected value '7'"),
        "quat.csv": (
            good.replace("-1.5,1,0,0,0,0.3", "-1.5,1,1,0,0,0.3"),
            r"line 3: the quaternion \(qw, qx, qy, qz\) has norm 1.41",
        ),
        "empty.csv": ('"base",,,,,,,"tool",,,,,,,"time",\n', "no data rows"),
    }
    for name, (text, message) in cases.items():
        with pytest.raises(DataError, match=message):
            read_recording(write(tmp_path, name, text), format="testbench")
    with pytest.raises(DataError, match="'time' is column 7"):
        read_recording(
            write(tmp_path, "six.csv", '"base",,,,,,"time"\n1,2,3,1,0,0,0\n'), format="testbench"
        )
    with pytest.raises(DataError, match="no 'time' column"):
        read_recording(write(tmp_path, "kinid.csv", "hand.x,hand.y\n"), format="testbench")


def test_sniffing_picks_the_reader(tmp_path: Path) -> None:
    for name in ("motive", "testbench"):
        fmt = recording_formats().get(name)
        assert fmt.suffixes == (".csv",) and fmt.sniff is not RecordingFormat.sniff
        assert not fmt.can_write()
    motive = write(tmp_path, "a.csv", motive_text())
    bench = write(tmp_path, "b.csv", bench_text())
    wide = tmp_path / "c.csv"
    write_recording(read_recording(bench), wide)  # the kinid wide CSV
    empty = write(tmp_path, "d.csv", "")
    binary = tmp_path / "e.csv"
    binary.write_bytes(b"\xff\xfe\x00\x01PK\x03\x04")
    assert [sniff_motive(p) for p in (motive, bench, wide, empty, binary)] == [True] + [False] * 4
    assert [sniff_testbench(p) for p in (motive, bench, wide, empty, binary)] == [
        False,
        True,
        False,
        False,
        False,
    ]
    assert not sniff_motive(tmp_path / "missing.csv") and not sniff_testbench(
        tmp_path / "missing.csv"
    )
    assert read_recording(motive).meta["format"] == "motive"
    assert read_recording(bench).meta["format"] == "testbench"
    assert read_recording(wide).meta["format"] == "csv"
    # format= overrides the sniffing, also for other suffixes.
    with pytest.raises(DataError, match="unknown column 1 'base'"):
        read_recording(bench, format="csv")
    with pytest.raises(DataError, match="is not a Motive CSV export"):
        read_recording(wide, format="motive")
    txt = write(tmp_path, "take.txt", motive_text())
    assert read_recording(txt, format="motive").bodies == ["Hand A"]
    assert (
        read_recording(write(tmp_path, "k.dat", bench_text()), format="Testbench").meta["format"]
        == "testbench"
    )


def test_readers_set_format_when_called_directly(tmp_path: Path) -> None:
    assert read_motive(write(tmp_path, "a.csv", motive_text())).meta["format"] == "motive"
    assert read_testbench(write(tmp_path, "b.csv", bench_text())).meta["format"] == "testbench"


# --- real files -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def motive_take() -> Recording:
    return read_recording(MOTIVE_TAKE)


@needs_motive
def test_real_motive_take(motive_take: Recording) -> None:
    recording = motive_take
    assert recording.meta["format"] == "motive"
    assert recording.n_frames == 1755
    assert recording.bodies == HAND_BODIES  # spaces kept
    assert recording.meta["untracked_bodies"] == ["ForceTorque"]  # empty in every frame
    assert recording.meta["frame_rate"] == 120.0
    assert recording.rate() == pytest.approx(120.0, rel=1e-3)
    assert recording.meta["format_version"] == "1.23"
    assert recording.meta["take_name"] == "Take 2021-12-06 03.42.36 PM"
    assert recording.meta["capture_start_time"] == "2021-12-06 03.42.36.990 PM"
    assert recording.units == "mm"
    assert recording.time[0] == 0.0 and recording.time[-1] == pytest.approx(14.616667)
    # Frame 0 of ZF DP is at (-1117.415894, 704.125916, -389.244720) mm.
    np.testing.assert_allclose(
        recording.poses["ZF DP"][0, :3, 3], [-1.117415894, 0.704125916, -0.38924472]
    )
    for name, pose in recording.poses.items():
        positions = pose[~np.isnan(pose[:, 0, 0]), :3, 3]
        norms = np.linalg.norm(positions, axis=1)
        assert (norms > 0.5).all() and (norms < 3.0).all(), name  # metres, not millimetres
    tracked = recording.tracked()
    assert (~tracked["DAU DP"]).sum() == 25 and (~tracked["ZF MC"]).sum() == 77
    assert tracked["ZF DP"].all() and tracked["DAU MC"].all()
    assert not tracked["DAU DP"][120] and np.isnan(recording.poses["DAU DP"][120]).all()
    summary = recording.summary()
    assert summary.startswith("1755 frames, 4 bodies (ZF DP, DAU DP, DAU MC, ZF MC), 120 Hz,")
    assert summary.endswith("% missing")


def _marker_columns(path: Path, marker: str) -> np.ndarray:
    """``(frames, 3)`` millimetre positions of a ``Rigid Body Marker`` column triple."""
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    types, names = rows[2], rows[3]
    index = [
        i
        for i, (t, n) in enumerate(zip(types, names, strict=True))
        if t == "Rigid Body Marker" and n == marker
    ]
    assert len(index) == 3
    return np.array([[float(r[i]) if r[i] else np.nan for i in index] for r in rows[7:]])


@needs_motive
def test_real_motive_rotation_reproduces_rigid_body_markers(motive_take: Recording) -> None:
    # The export's own Rigid Body Marker columns are p + R m with m fixed in the body: the
    # quaternion order (X, Y, Z, W → w, x, y, z) and direction (body to world) must reproduce them.
    # DAU MC turns by up to 176 degrees in this take, so a wrong reading shows millimetres.
    pose = motive_take.poses["DAU MC"]
    for k in (1, 2, 3):
        marker = _marker_columns(MOTIVE_TAKE, f"DAU MC:Marker{k}") * 1e-3
        ok = ~np.isnan(marker).any(axis=1) & ~np.isnan(pose[:, 0, 0])
        local = np.einsum("mji,mj->mi", pose[ok, :3, :3], marker[ok] - pose[ok, :3, 3])
        assert np.abs(local - local.mean(axis=0)).max() < 2e-6  # metres


@needs_motive
def test_real_motive_units_override() -> None:
    recording = read_recording(MOTIVE_TAKE, units="m")
    np.testing.assert_allclose(
        recording.poses["ZF DP"][0, :3, 3], [-1117.415894, 704.125916, -389.24472]
    )


def _pivot_rms(recording: Recording) -> float:
    """RMS residual (m) of a fixed point of the tool, relative to the base (a knee pivot fit)."""
    base, tool = recording.poses["base"], recording.poses["tool"]
    ok = ~np.isnan(base[:, 0, 0]) & ~np.isnan(tool[:, 0, 0])
    rb, rt = base[ok, :3, :3], tool[ok, :3, :3]
    rot = np.einsum("mji,mjk->mik", rb, rt)
    pos = np.einsum("mji,mj->mi", rb, tool[ok, :3, 3] - base[ok, :3, 3])
    n = len(rot)
    matrix = np.concatenate([rot, -np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2).reshape(3 * n, 6)
    solution, *_ = np.linalg.lstsq(matrix, -pos.reshape(-1), rcond=None)
    residual = (matrix @ solution + pos.reshape(-1)).reshape(n, 3)
    return float(np.sqrt((residual**2).sum(axis=1).mean()))


@needs_knee
@pytest.mark.parametrize("name", KNEE_FILES)
def test_real_knee_file(name: str) -> None:
    path = KNEE_DIR / name
    recording = read_recording(path)
    assert recording.meta["format"] == "testbench"
    assert recording.bodies == ["base", "tool"]
    assert recording.units == "m"
    assert recording.rate() == pytest.approx(60.0, abs=1.0)
    tracked = recording.tracked()
    assert not tracked["base"][:3].any() and not tracked["tool"][:3].any()  # NaN rows masked
    assert tracked["base"][3:].all() and tracked["tool"][3:].all()
    for body, pose in recording.poses.items():
        positions = pose[3:, :3, 3]
        norms = np.linalg.norm(positions, axis=1)
        assert (norms > 1.0).all() and (norms < 2.0).all(), body  # about 1.5 m from the camera
    assert np.ptp(recording.poses["base"][3:, :3, 3], axis=0).max() < 1e-3  # the base is still
    assert 0.02 < np.ptp(recording.poses["tool"][3:, :3, 3], axis=0).max() < 0.3  # the tibia moves
    assert recording.summary().startswith(
        f"{recording.n_frames} frames, 2 bodies (base, tool), 59."
    )


@needs_knee
def test_real_knee_quaternion_order_is_physical() -> None:
    # Read scalar first, a point of the tool stays within a few mm of a fixed point of the base
    # (the knee); read scalar last the same fit leaves 60-80 mm
    # (see kinid.recording.formats.testbench_csv).
    recording = read_recording(KNEE_DIR / "pros_th_2.csv")
    assert _pivot_rms(recording) < 3e-3
    raw = np.loadtxt(KNEE_DIR / "pros_th_2.csv", delimiter=",", skiprows=4, usecols=range(14))
    lines = np.arange(len(raw))
    scalar_last = {
        body: quaternion_poses(
            raw[:, 7 * b : 7 * b + 3],
            raw[:, 7 * b + 3 : 7 * b + 7][:, [3, 0, 1, 2]],  # read (x, y, z, w)
            path=Path("x"),
            body=body,
            lines=lines,
            order="",
        )
        for b, body in enumerate(("base", "tool"))
    }
    wrong = Recording.from_arrays(scalar_last)
    assert _pivot_rms(wrong) > 0.03
