"""OpenSim .trc marker files (kinid.recording.formats.trc): round trip, gaps, bad headers."""

from __future__ import annotations

import json

import numpy as np
import pytest

import kinid
from kinid.errors import DataError
from kinid.recording.formats.trc import read_trc, sniff_trc
from kinid.recording.io import write_recording


def _markers(frames: int = 40) -> kinid.Recording:
    rng = np.random.default_rng(0)
    points = {}
    for name in ("femur:F1", "femur:F2", "tibia:T1"):
        track = 0.1 * rng.normal(size=(frames, 3))
        track[5:12] = np.nan  # a burst gap
        points[name] = track
    return kinid.Recording.from_arrays({}, np.arange(frames) / 100.0, points=points)


def test_a_round_trip_keeps_every_marker_gap_and_time_stamp(tmp_path):
    recording = _markers()
    path = tmp_path / "walk.trc"
    write_recording(recording, path)
    assert sniff_trc(path)
    back = kinid.read_recording(path)
    assert back.meta["format"] == "trc" and back.units == "mm"
    assert list(back.points) == list(recording.points) and not back.poses
    for name, track in recording.points.items():
        np.testing.assert_allclose(back.points[name], track, atol=1e-9)
        assert np.isnan(back.points[name][5:12]).all()
    np.testing.assert_allclose(back.time, recording.time)
    assert back.meta["frame_rate"] == pytest.approx(100.0)
    write_recording(back, tmp_path / "again.trc")  # idempotent: the same text again
    assert (tmp_path / "again.trc").read_text().splitlines()[1:] == path.read_text().splitlines()[
        1:
    ]


def _file(tmp_path, header="100\t100\t2\t2\tmm\t100\t1\t2", rows=None, names="A\t\t\tB\t\t"):
    rows = rows or ["1\t0.00\t1\t2\t3\t4\t5\t6", "2\t0.01\t1\t2\t3\t\t\t"]
    text = "\n".join(
        [
            "PathFileType\t4\t(X/Y/Z)\tt.trc",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames",
            header,
            f"Frame#\tTime\t{names}",
            "\t\tX1\tY1\tZ1\tX2\tY2\tZ2",
            "",
            *rows,
        ]
    )
    path = tmp_path / "t.trc"
    path.write_text(text + "\n")
    return path


def test_blank_cells_and_short_rows_are_gaps_and_units_scale(tmp_path):
    recording = read_trc(_file(tmp_path))
    np.testing.assert_allclose(recording.points["A"], [[1e-3, 2e-3, 3e-3]] * 2)
    assert np.isnan(recording.points["B"][1]).all()
    metres = read_trc(_file(tmp_path, header="100\t100\t2\t2\tm\t100\t1\t2"))
    np.testing.assert_allclose(metres.points["A"][0], [1, 2, 3])
    assert read_trc(_file(tmp_path), units="m").points["A"][0, 0] == 1.0
    rows = ["1\t0.00\t1\t2\t3\t4\t5\t6", "2\t0.01\t1\t2\t3"]  # stops early
    assert np.isnan(read_trc(_file(tmp_path, rows=rows)).points["B"][1]).all()


def test_a_sidecar_assigns_the_markers_and_leaves_the_others_out(tmp_path):
    path = _file(tmp_path)
    (tmp_path / "t.clusters.json").write_text(json.dumps({"segments": {"shank": ["B"]}}))
    recording = read_trc(path)
    assert list(recording.points) == ["shank:B"]
    assert recording.meta["unused_markers"] == ["A"]
    (tmp_path / "t.clusters.json").write_text(json.dumps({"segments": {"shank": ["C"]}}))
    with pytest.raises(DataError, match=r"marker\(s\) 'C' of the definition are not in t.trc"):
        read_trc(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"header": "100\t100\t2\t3\tmm\t100\t1\t2"}, "NumMarkers 3 but line 4 names 2 markers"),
        ({"header": "100\t100\t5\t2\tmm\t100\t1\t2"}, "NumFrames 5 but the file has 2 data rows"),
        ({"header": "100\t100\t2\t2\tfurlong\t100\t1\t2"}, "unsupported Units 'furlong'"),
        ({"header": "100\t100\t2\t2"}, "lacks Units"),
        ({"names": "A\t\t\tA\t\t"}, "marker label.*'A' more than once"),
        ({"rows": ["1\t0\t1\t2\tx\t4\t5\t6", "2\t1\t1\t2\t3"]}, "line 7: a cell is not a number"),
    ],
)
def test_bad_files_are_refused_in_one_line_naming_the_file(tmp_path, change, message):
    path = _file(tmp_path, **change)
    with pytest.raises(DataError, match=message) as info:
        kinid.read_recording(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_a_wrong_header_count_writes_nothing_on_the_command_line(tmp_path):
    from click.testing import CliRunner

    from kinid.cli.main import cli

    path = _file(tmp_path, header="100\t100\t2\t3\tmm\t100\t1\t2")
    out = tmp_path / "run"
    model = str(kinid.__file__).replace("kinid/__init__.py", "models/knee_1dof.urdf")
    result = CliRunner().invoke(
        cli, ["identify", "--robot", model, "--data", str(path), "--out", str(out)]
    )
    assert result.exit_code != 0 and "NumMarkers 3" in result.output
    assert len(result.output.strip().splitlines()) == 1 and not out.exists()


def test_poses_cannot_go_to_a_trc(tmp_path):
    recording = kinid.Recording.from_arrays({"femur": np.tile(np.eye(4), (3, 1, 1))})
    with pytest.raises(DataError, match="holds markers only.*femur"):
        write_recording(recording, tmp_path / "x.trc")
