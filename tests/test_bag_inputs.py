"""ROS bags as recorded in every command that takes --data: identify, --resume, compare, data.

A robot calibration recorded like ``ros2 bag record -o cal /joint_states /tracker/point /tf``: a
ROS 2 bag directory (any name, ``cal.bag`` included), its ``.db3`` / ``.mcap`` file, or a ROS 1
``.bag`` file. A directory's digest covers ``metadata.yaml`` and the storage files it lists.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.identify.learning.training import Trainer
from kinid.runs.inputs import directory_digest, input_digest
from kinid.runs.layout import INPUTS_FILE
from kinid.tools.calibration_sim import simulate_calibration

from .conftest import REPO
from .test_rosbag import JOINTS, POINT, TF, Bag

ARM = REPO / "models" / "arm_6dof.urdf"
FRAMES = 40
MAP = ("--map", "/tracker/point=flange")
TINY = ("--epochs", "2", "--warmup-epochs", "1", "--no-refine", "--checkpoint-every", "0", "-q")
LAYOUTS = {  # name: (the bag's name, storage, the --data path inside it: a storage file)
    "ros2-dir": ("cal", "sqlite3", None),
    "ros2-dir-named-cal.bag": ("cal.bag", "sqlite3", None),
    "db3-file": ("cal", "sqlite3", ".db3"),
    "mcap-dir": ("cal", "mcap", None),
    "mcap-file": ("cal", "mcap", ".mcap"),
    "ros1-file": ("cal.bag", "ros1", None),
}
DIRECTORIES = [
    name for name, (_, storage, inner) in LAYOUTS.items() if storage != "ros1" and not inner
]


@pytest.fixture(scope="module")
def calibration() -> kinid.Recording:
    """An arm's joint readings and a laser tracker's reflector on its flange."""
    recording, _ = simulate_calibration(kinid.load_robot(ARM), "flange", FRAMES, measure="point")
    return recording


def _write(folder: Path, layout: str, recording: kinid.Recording, shift: float = 0.0) -> Path:
    """The recording as a bag of ``layout`` in ``folder``; returns the path to pass as --data."""
    name, storage, inner = LAYOUTS[layout]
    names = list(recording.joints)
    bag = Bag()
    for k in range(FRAMES):
        t = 10.0 + k / 10
        bag.pose("/tracker/point", POINT, t, recording.points["flange"][k] + shift)
        bag.pose("/joint_states", JOINTS, t, [recording.joints[n][k] for n in names], child=names)
        if storage != "ros1":  # the robot's own tf tree, left out (ROS 1's store lacks tf2_msgs)
            bag.pose("/tf", TF, t, (0.1, 0.0, 0.0), frame="base", child="link1")
    folder.mkdir(parents=True, exist_ok=True)
    path = bag.write(folder / name, storage)
    return next(path.glob(f"*{inner}")) if inner else path


def _invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def _interrupted(data: Path, out: Path, monkeypatch) -> None:
    """``kinid identify`` stopped by Ctrl-C at its first training step (after a checkpoint)."""

    def interrupt(trainer, frames):
        raise KeyboardInterrupt

    with monkeypatch.context() as patched:
        patched.setattr(Trainer, "_step", interrupt)
        result = _invoke("identify", "--robot", ARM, "--data", data, *MAP, "--out", out, *TINY)
    assert result.exit_code == 130, result.output
    assert (out / INPUTS_FILE).is_file()


def _one_line_error(result) -> str:
    assert result.exit_code != 0 and isinstance(result.exception, SystemExit), result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    return lines[0]


@pytest.mark.parametrize(
    ("layout", "slash"), [*((name, "") for name in LAYOUTS), *((d, "/") for d in DIRECTORIES)]
)
def test_kinid_data_reads_every_layout(calibration, tmp_path, layout, slash) -> None:
    """``kinid data cal``, ``cal/``, ``cal.bag/``, ``cal/cal.db3``, ``cal.bag`` (ROS 1)..."""
    data = _write(tmp_path, layout, calibration)
    result = _invoke("data", f"{data}{slash}")
    assert result.exit_code == 0, result.output
    assert f"rosbag, {FRAMES} frames, 1 bodies (/tracker/point (point)), 6 joint" in result.output
    assert f"/joint_states  sensor_msgs/msg/JointState  {FRAMES} messages  read" in result.output


@pytest.mark.parametrize(
    "layout",
    [
        name if name == "ros2-dir" else pytest.param(name, marks=pytest.mark.slow)
        for name in LAYOUTS
        if name != "mcap-file"
    ],
)
def test_identify_and_resume_read_every_layout(calibration, tmp_path, layout, monkeypatch):
    """The run records the bag (a directory as the directory) and its digest; resume reads it."""
    data, out = _write(tmp_path / "bag", layout, calibration), tmp_path / "run"
    _interrupted(data, out, monkeypatch)
    inputs = json.loads((out / INPUTS_FILE).read_text())["inputs"]
    assert inputs["data"] == str(data) and inputs["data_abs"] == str(data.resolve())
    bag = data.parent if LAYOUTS[layout][2] else data
    expected = directory_digest(bag) if bag.is_dir() else input_digest(data)
    assert inputs["digests"]["data"] == expected
    resumed = _invoke("identify", "--resume", out, "-q")
    assert resumed.exit_code == 0, resumed.output
    report = json.loads((out / "report.json").read_text())
    assert report["data"]["source"] == str(data)
    assert report["data"]["source_abs"] == str(data.resolve())
    assert report["data"]["frames"] == FRAMES


def test_identify_on_a_bag_directory_named_like_a_ros1_bag(calibration, tmp_path, monkeypatch):
    """``ros2 bag record -o cal.bag``; ``kinid identify --data cal.bag/``, default --out."""
    _write(tmp_path, "ros2-dir-named-cal.bag", calibration)
    monkeypatch.chdir(tmp_path)
    result = _invoke("identify", "--robot", ARM, "--data", "cal.bag/", *MAP, *TINY)
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "kinid-runs" / "cal-001" / "report.json").read_text())
    assert report["data"]["source"] == "cal.bag"
    assert report["data"]["source_abs"] == str((tmp_path / "cal.bag").resolve())


@pytest.mark.parametrize("layout", ["ros2-dir", "db3-file", "mcap-file", "ros1-file"])
def test_resume_refuses_a_bag_whose_storage_changed(calibration, tmp_path, layout, monkeypatch):
    data, out = _write(tmp_path / "bag", layout, calibration), tmp_path / "run"
    bag = data.parent if LAYOUTS[layout][2] else data  # the ROS 2 directory, or the ROS 1 file
    _interrupted(data, out, monkeypatch)
    before = input_digest(data)
    if LAYOUTS[layout][1] != "ros1":  # a file beside the bag's own changes nothing
        (bag / "notes.txt").write_text("calibration of 3 March\n")
        assert input_digest(data) == before
    metadata = (bag / "metadata.yaml").read_bytes() if bag.is_dir() else None
    moved = tmp_path / "moved"
    _write(moved, layout, calibration, shift=0.001)  # the same messages, 1 mm elsewhere
    name = LAYOUTS[layout][0]
    for file in (moved / name).iterdir() if (moved / name).is_dir() else [moved / name]:
        shutil.copyfile(file, (bag / file.name) if bag.is_dir() else data)
    if metadata is not None:
        assert (bag / "metadata.yaml").read_bytes() == metadata  # the storage alone differs
    stored = (out / INPUTS_FILE).read_bytes()
    line = _one_line_error(_invoke("identify", "--resume", out))
    assert "changed since the run started" in line and str(bag.resolve()) in line, line
    if bag.is_dir():
        assert "metadata.yaml or a storage file it lists" in line, line
    assert (out / INPUTS_FILE).read_bytes() == stored  # still resumable


def test_a_bag_directorys_digest_covers_metadata_and_listed_storage(calibration, tmp_path):
    bag = _write(tmp_path, "ros2-dir", calibration)
    digest = directory_digest(bag)
    assert input_digest(bag) == input_digest(next(bag.glob("*.db3"))) == digest
    (bag / "run").mkdir()  # a run written into the bag directory
    (bag / "run" / "report.json").write_text("{}")
    assert directory_digest(bag) == digest
    with (bag / "metadata.yaml").open("a") as handle:
        handle.write("# edited\n")
    assert directory_digest(bag) != digest


@pytest.mark.slow
def test_compare_grids_bags_and_a_rerun_keeps_the_finished_runs(calibration, tmp_path):
    """A grid's tasks name the bag (a directory as the directory); a rerun finds them finished."""
    layouts = ["ros2-dir-named-cal.bag", "mcap-file"]  # each run is a whole identify: two
    paths = [_write(tmp_path / layout, layout, calibration) for layout in layouts]
    out = tmp_path / "grid"
    argv = ["compare", "--robot", ARM, *MAP, "--reg", "ae", "--seeds", "1", "--epochs", "2"]
    argv += ["-E", "hidden=16"]
    argv += ["--jobs", "1", "--out", out]
    for path in paths:
        argv += ["--data", path]
    result = _invoke(*argv)
    assert result.exit_code == 0, result.output
    runs = sorted((out / "recordings").glob("*/runs/*/report.json"))
    assert len(runs) == len(layouts)
    sources = {json.loads(r.read_text())["data"]["source_abs"] for r in runs}
    assert sources == {str(p.resolve()) for p in paths}
    again = _invoke(*argv)
    assert again.exit_code == 0, again.output
    assert "2 of 2 runs finished before and are kept; nothing to run" in again.output


def test_directories_that_are_no_bag_or_read_as_another_format_fail_in_one_line(
    calibration, tmp_path
):
    bag = _write(tmp_path, "ros2-dir", calibration)
    line = _one_line_error(_invoke("data", tmp_path / "bag-less"))
    assert "no such file" in line
    (tmp_path / "empty").mkdir()
    line = _one_line_error(_invoke("data", tmp_path / "empty"))
    assert "is a directory" in line and "metadata.yaml" in line
    line = _one_line_error(_invoke("data", bag, "--format", "npz"))
    assert str(bag) in line and "'rosbag'" in line
    line = _one_line_error(
        _invoke("identify", "--robot", ARM, "--data", bag, *MAP, "--out", bag, "--force", *TINY)
    )
    assert "would delete the run's own input" in line
    assert kinid.read_recording(bag).n_frames == FRAMES  # the bag is still there
