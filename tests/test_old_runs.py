"""Runs and checkpoints written by older kinid versions: shown, plotted, reported, or refused.

``tests/data/old_runs/`` holds a finished run of kinid 0.1.0 (commit 7ffaf48); a checkpoint of
another format is refused in one line saying which format and versions wrote it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from kinid.cli.main import cli
from kinid.tools.summary import summary_lines

REPO = Path(__file__).resolve().parents[1]
OLD = REPO / "tests" / "data" / "old_runs" / "hand_demo_0_1_7ffaf48"


class _Pickled:
    """An object a format-1 checkpoint held (its state scraped from the run's attributes)."""


@pytest.fixture
def old_run(tmp_path) -> Path:
    copy = tmp_path / "hand_demo-001"
    shutil.copytree(OLD, copy)
    return copy


def _ok(*args: str) -> str:
    result = CliRunner().invoke(cli, [str(a) for a in args])
    assert result.exit_code == 0 and "Traceback" not in result.output, result.output
    return result.output


def test_an_old_run_is_shown_even_where_its_start_model_is_not(old_run, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where models/hand.urdf, as the run recorded it, is not
    output = _ok("show", old_run)
    assert "q columns: ZF_MCP_to_DAU_CMC" in output
    assert "differences from the start model: not shown" in output and "models/hand.urdf" in output


def test_an_old_run_whose_start_model_is_found_is_diffed_plotted_and_reported(old_run, monkeypatch):
    monkeypatch.chdir(REPO)  # the run recorded its model as models/hand.urdf, from the repo root
    assert "differences from models/hand.urdf:" in _ok("show", old_run)
    _ok("plot", old_run)
    assert (old_run / "axes.png").stat().st_size > 0
    _ok("report", old_run, "--html")
    page = (old_run / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "ZF_PIP1_to_ZF_DIP" in page


def test_an_old_report_evaluates_and_summarises(old_run):
    output = _ok(
        "evaluate", "--report", old_run, "--truth", REPO / "models" / "hand_demo_truth.json"
    )
    assert "12 entries: axis error max 0.2300°" in output
    report = json.loads((old_run / "report.json").read_text())
    lines = summary_lines(report, 1.0, old_run, [])
    assert lines[0].startswith("val_mse 9.78e-06")


def test_a_checkpoint_of_another_format_is_refused_naming_its_format_and_versions(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"robot": "r.urdf", "data": "d.npz"}))
    state = {"format": 1, "versions": {"kinid": "0.0.9", "torch": "2.2.0", "numpy": "1.26"}}
    torch.save(state, run / "checkpoint.pt")
    result = CliRunner().invoke(cli, ["identify", "--resume", str(run)])
    assert result.exit_code != 0 and "Traceback" not in result.output, result.output
    line = result.output.strip().splitlines()[-1]
    assert (
        line.startswith("Error:")
        and "checkpoint format 1, written by kinid 0.0.9, torch 2.2.0" in line
    )
    assert "resumes format 2 only: start the run again without --resume" in line


def test_a_checkpoint_this_kinid_cannot_load_says_it_may_be_an_older_kinids(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"robot": "r.urdf", "data": "d.npz"}))
    torch.save({"format": 1, "run": _Pickled()}, run / "checkpoint.pt")  # an object, pickled
    result = CliRunner().invoke(cli, ["identify", "--resume", str(run)])
    line = result.output.strip().splitlines()[-1]
    assert line.startswith("Error:") and "older than checkpoint format 2" in line, result.output
