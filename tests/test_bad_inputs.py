"""The corpus of bad inputs (``tests/data/bad/``): one file (or bag directory) per case, each
refused in one ``Error:`` line that names it, with nothing written.

Every entry of the directory is listed in :data:`CASES` and every case is there, so the corpus
stays in the repository as the tests use it. The binary entries are written by
``tests/data/make_bad_inputs.py``; the text ones by hand. The table of what each class of input
gets is in ``docs/reliability.md``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from kinid.cli.main import cli

from .conftest import REPO

BAD = REPO / "tests" / "data" / "bad"
KNEE = REPO / "models" / "knee_1dof.urdf"
DEMO = REPO / "models" / "hand_demo.npz"

CASES: dict[str, tuple[str, str]] = {
    # model files: kinid identify --robot FILE
    "limits_swapped.urdf": ("model", "lower limit 1.5 above its upper limit -1.5"),
    "not_xml.urdf": ("model", "not_xml.urdf:8: malformed XML"),
    "unknown_joint_type.urdf": ("model", "unknown joint type 'revolut'; available:"),
    "range_reversed.xml": ("model", "limited joint needs range[0] < range[1]; got 1.5 -1.5"),
    # recordings: kinid identify --data FILE
    "infinite_cell.csv": ("data", "line 3: column 'hand.y': 'inf' is not a finite number"),
    "time_backwards.csv": ("data", "frame 3: time 0.01 s is earlier than 0.02 s at frame 2"),
    "no_pose_columns.csv": ("data", "line 1: unknown column 2 'temperature'"),
    "motive_header_only.csv": ("data", "no data rows after the 'Frame' header row"),
    "testbench_header_only.csv": ("data", "no data rows after the header"),
    "frames_lie.trc": ("data", "the header says NumFrames 300 but the file has 3 data rows"),
    "lying_header.npz": ("data", "member 'hand.npy' declares an array of 5.12e+14 bytes"),
    "pickled_code.npy": ("pickle", "the pickle refers to posix.getpid; only NumPy arrays"),
    "parameter_dims.c3d": ("data", "173 dimensions (at most 7"),
    # hostile bags: kinid identify --data BAG
    "truncated.bag": ("data", "cannot read the ROS bag: Bag index looks damaged"),
    "bag_bad_crc": ("data", "cannot read the ROS bag: Chunk checksum mismatch"),
    "bag_cdr_garbage": ("data", "topic /flange: a geometry_msgs/msg/PoseStamped message does not"),
    "bag_without_storage": ("data", "cannot read the ROS bag: Some database files are missing"),
    # damaged and old runs
    "run_report_truncated": ("plot", "report.json: is damaged (Expecting value"),
    "run_checkpoint_format_1": ("resume", "checkpoint format 1, written by kinid 0.0.9"),
}
"""Corpus entry → (how it is given to kinid, what the error line says)."""


def _args(name: str, how: str, out: Path) -> list[str]:
    path = str(BAD / name)
    if how == "plot":
        return ["plot", path]
    if how == "resume":
        return ["identify", "--resume", path]
    robot, data = (path, str(DEMO)) if how == "model" else (str(KNEE), path)
    extra = ["--allow-pickle"] if how == "pickle" else []
    return ["identify", "--robot", robot, "--data", data, "--out", str(out), *extra]


def _listing(path: Path) -> list[tuple[str, int]]:
    entries = [path] if path.is_file() else sorted(path.rglob("*"))
    return [(str(p), p.stat().st_mtime_ns) for p in entries]


def test_the_corpus_is_every_case_and_every_case_is_in_it() -> None:
    assert sorted(p.name for p in BAD.iterdir()) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_bad_input_is_one_error_line_and_nothing_written(name: str, tmp_path: Path) -> None:
    how, expected = CASES[name]
    before = _listing(BAD / name)
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, _args(name, how, out))
    assert result.exit_code != 0 and "Traceback" not in result.output, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    assert f"bad/{name}" in lines[0] and expected in lines[0], lines[0]
    assert not out.exists() and _listing(BAD / name) == before


def test_the_reliability_table_cites_tests_that_exist() -> None:
    """Every ``test_x.py::test_name`` of docs/reliability.md is a test of that file."""
    text = (REPO / "docs" / "reliability.md").read_text()
    cited = set(re.findall(r"`(test_\w+\.py)::(test_\w+)`", text))
    assert len(cited) > 40
    missing = [
        f"{module}::{name}"
        for module, name in sorted(cited)
        if not re.search(rf"^def {name}\(", (REPO / "tests" / module).read_text(), re.M)
    ]
    assert not missing, missing
    named = set(re.findall(r"`([\w.]+)`", text))
    assert not set(CASES) - named, sorted(set(CASES) - named)  # every corpus file in the table
