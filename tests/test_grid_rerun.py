"""Rerunning a grid into the same --out runs only what did not finish; the grid progress."""

from __future__ import annotations

import io
import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.cli.progress import GridProgress
from kinid.tools.grid import GridMismatchError, is_finished, make_grid, run_compare

from .conftest import KNEE

TINY = {"epochs": 2, "warmup_epochs": 1, "refine": False}


@pytest.fixture(scope="module")
def take(tmp_path_factory) -> Path:
    recording, _, _ = kinid.simulate(kinid.load_robot(KNEE), 300, seed=0)
    path = tmp_path_factory.mktemp("rerun") / "A" / "take1.npz"
    path.parent.mkdir()
    kinid.write_recording(recording, path)
    return path


def _mtimes(tasks) -> list[int]:
    return [(Path(t.out) / "report.json").stat().st_mtime_ns for t in tasks]


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_a_rerun_runs_only_the_failed_and_missing_runs(take):
    threads = ThreadPoolExecutor(1)  # in-process: the rerun logic is the subject, not the pool
    late = take.parent.parent / "B" / "take1.npz"  # not there yet: its runs fail
    out = take.parent.parent / "grid"
    tasks = make_grid([KNEE], [take, late], ["ae"], 2, out, config=TINY)
    first = run_compare(tasks, out, executor=threads)
    assert [("error" in r) for r in first.records] == [False, False, True, True]
    assert (out / "errors.csv").exists() and "## Failures (2)" in first.table
    kept = _mtimes(tasks[:2])
    late.parent.mkdir()
    late.write_bytes(take.read_bytes())
    seen = []
    second = run_compare(tasks, out, executor=threads, progress=seen.append)
    assert second.skipped == tasks[:2]
    assert [r["task"]["out"] for r in seen] and {r["task"]["out"] for r in seen} == {
        t.out for t in tasks[2:]
    }
    assert _mtimes(tasks[:2]) == kept  # untouched
    assert all(is_finished(t) for t in tasks)
    assert not (out / "errors.csv").exists() and "Failures" not in second.table
    third = run_compare(tasks, out, executor=threads)
    assert third.records == [] and len(third.skipped) == 4
    other = make_grid([KNEE], [take, late], ["ae"], 3, out, config=TINY)
    with pytest.raises(GridMismatchError, match=r"seed: 0, 1 there; 0, 1, 2 here.*--force"):
        run_compare(other, out)
    (Path(tasks[0].out) / "grid_task.json").write_text(json.dumps({"other": "task"}))
    assert not is_finished(tasks[0])  # a run of another task is not this task's
    threads.shutdown()


def test_compare_rerun_skips_finished_runs_and_force_starts_over(take, tmp_path):
    out = tmp_path / "grid"
    argv = ["compare", "--robot", str(KNEE), "--data", str(take), "--reg", "ae"]
    argv += ["--seeds", "1", "--epochs", "2", "--jobs", "1", "--out", str(out)]
    assert CliRunner().invoke(cli, argv).exit_code == 0
    tasks = make_grid([KNEE], take, ["ae"], 1, out)
    before = _mtimes(tasks)
    again = CliRunner().invoke(cli, argv)
    assert again.exit_code == 0, again.output
    assert "1 of 1 runs finished before and are kept; nothing to run" in again.output
    assert _mtimes(tasks) == before
    changed = CliRunner().invoke(cli, [*argv, "--epochs", "3"])
    assert changed.exit_code != 0
    assert "holds another grid (config.epochs: 2 there; 3 here)" in changed.output
    assert "--force" in changed.output
    forced = CliRunner().invoke(cli, [*argv, "--force", "-q"])
    assert forced.exit_code == 0, forced.output
    assert all(a != b for a, b in zip(_mtimes(tasks), before, strict=True))


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _record(seed: int, error: str | None = None) -> dict:
    task = {"label": "knee", "reg": "ae", "seed": seed, "recording": "A-take1"}
    if error:
        return {"task": task, "error": error}
    return {"task": task, "metrics": {"val_mse": 1.5e-4}, "seconds": 3.0}


def test_grid_progress_plain_lines_and_a_bar_on_a_terminal():
    now = [100.0]
    plain = io.StringIO()
    progress = GridProgress(2, skipped=1, show_recording=True, stream=plain, clock=lambda: now[0])
    now[0] += 10
    progress(_record(0))
    now[0] += 10
    progress(_record(1, "DataError: no such file"))
    progress.close()
    lines = plain.getvalue().splitlines()
    assert lines[0] == (
        "[1/2 done, 0 failed, 0:10 elapsed, ETA 0:10] "
        "A-take1: knee ae seed 0: val_mse 0.00015 in 3 s"
    )
    assert lines[1].startswith("[2/2 done, 1 failed, 0:20 elapsed, ETA 0:00]")
    assert lines[1].endswith("seed 1: FAILED: DataError: no such file")
    assert lines[2] == "grid: 2 runs in 0:20, 1 failed, 1 finished before and kept"
    terminal = _Terminal()
    bar = GridProgress(4, stream=terminal, clock=lambda: now[0])
    bar(_record(0))
    bar.tick()
    text = terminal.getvalue()
    assert "\r\x1b[Kknee ae seed 0: val_mse" in text
    assert "grid [######------------------] 1/4 done, 0 failed" in text
    quiet = io.StringIO()
    GridProgress(1, quiet=True, stream=quiet)(_record(0))
    assert quiet.getvalue() == ""


def test_compare_force_never_deletes_a_recording_inside_its_out(tmp_path):
    """``--out`` holding the grid's own recording: ``--force`` refuses instead of deleting it."""
    out = tmp_path / "grid"
    out.mkdir()
    recording, _, _ = kinid.simulate(kinid.load_robot(KNEE), 50, seed=0)
    data = out / "take.npz"
    kinid.write_recording(recording, data)
    (out / "notes.txt").write_text("a folder of the user's")
    argv = ["compare", "--robot", str(KNEE), "--data", str(data), "--reg", "ae", "--seeds", "1"]
    result = CliRunner().invoke(cli, [*argv, "--out", str(out), "--force", "-q"])
    assert result.exit_code != 0 and "would delete the run's own input(s)" in result.output
    assert data.exists() and (out / "notes.txt").exists()
