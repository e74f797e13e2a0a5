"""Grids over many recordings: --data globs, labels for shared stems, per/over-recording tables."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import DataError
from kinid.tools.grid import (
    expand_recordings,
    failures,
    make_grid,
    markdown_table,
    recording_labels,
    summarize,
    summarize_over_recordings,
)

from .conftest import KNEE


def test_glob_expansion_sorted_deduplicated_and_no_match_names_the_pattern(tmp_path):
    for name in ("b/take2.npz", "a/take1.npz", "b/take1.npz", "a/notes.txt"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("")
    pattern = str(tmp_path / "*" / "take*.npz")
    found = expand_recordings([pattern, tmp_path / "a" / "take1.npz"])
    assert [p.relative_to(tmp_path).as_posix() for p in found] == [
        "a/take1.npz",
        "b/take1.npz",
        "b/take2.npz",
    ]
    nothing = str(tmp_path / "*" / "walk*.c3d")
    with pytest.raises(DataError, match="no file matches") as caught:
        expand_recordings([nothing])
    assert nothing in str(caught.value)
    with pytest.raises(DataError, match="no such recording"):
        expand_recordings([tmp_path / "c" / "take1.npz"])


def test_recordings_that_share_a_stem_get_unique_labels_and_directories(tmp_path):
    assert recording_labels(["s/A/walk.npz", "s/B/run.npz"]) == ["walk", "run"]
    assert recording_labels(["s/A/take1.npz", "s/B/take1.npz", "s/B/take2.npz"]) == [
        "A-take1",
        "B-take1",
        "B-take2",
    ]
    assert recording_labels(["s/A/take1.npz", "s/A/take1.csv"]) == ["0-take1", "1-take1"]
    tasks = make_grid([KNEE], ["s/A/take1.npz", "s/B/take1.npz"], ["ae"], 2, tmp_path)
    assert len({t.out for t in tasks}) == 4
    assert Path(tasks[0].out) == tmp_path / "recordings" / "A-take1" / "runs" / "knee_1dof-ae-0"
    assert {t.recording for t in tasks} == {"A-take1", "B-take1"}
    single = make_grid([KNEE], "s/A/take1.npz", ["ae"], 1, tmp_path)
    assert Path(single[0].out) == tmp_path / "runs" / "knee_1dof-ae-0"  # as before


def _fake_run(task, val_mse: float) -> None:
    out = Path(task.out)
    out.mkdir(parents=True)
    metrics = {"val_mse": val_mse, "val_pos_rmse_mm": 1.0, "val_rot_rmse_deg": 0.5}
    report = {"metrics": {**metrics, "train_mse": val_mse}, "timing": {"total": 2.0}}
    (out / "report.json").write_text(json.dumps(report))


def test_per_recording_and_over_recording_summaries(tmp_path):
    tasks = make_grid([KNEE], ["s/A/take1.npz", "s/B/take1.npz"], ["ae", "ica"], 2, tmp_path)
    values = {("A-take1", "ae"): [1.0, 3.0], ("B-take1", "ae"): [5.0, 7.0]}
    values |= {("A-take1", "ica"): [2.0, 2.0], ("B-take1", "ica"): [4.0, None]}
    for task in tasks:
        value = values[(task.recording, task.reg)][task.seed]
        if value is None:
            out = Path(task.out)
            out.mkdir(parents=True)
            (out / "error.json").write_text(json.dumps({"error": "it broke", "type": "X"}))
        else:
            _fake_run(task, value)
    per = {(r["recording"], r["reg"]): r for r in summarize(tasks)}
    assert per[("A-take1", "ae")]["val_mse_mean"] == 2.0
    assert per[("B-take1", "ica")]["runs"] == 1 and per[("B-take1", "ica")]["failed"] == 1
    over = {r["reg"]: r for r in summarize_over_recordings(tasks)}
    assert over["ae"]["recordings"] == 2 and over["ae"]["runs"] == 4
    assert over["ae"]["val_mse_mean"] == 4.0  # mean of the recordings' means 2 and 6
    assert math.isclose(over["ae"]["val_mse_std"], math.sqrt(8.0))
    assert over["ica"]["val_mse_mean"] == 3.0 and over["ica"]["failed"] == 1
    table = markdown_table(summarize_over_recordings(tasks))
    assert "| model | reg | recordings | runs | val_mse |" in table
    assert "| knee_1dof | ica | 2 | 3 (1 failed) | 3 ± 1.4 |" in table
    assert "| A-take1 | knee_1dof | ae | 2 |" in markdown_table(summarize(tasks))
    (failed,) = failures(tasks)
    assert (failed["recording"], failed["reg"], failed["seed"]) == ("B-take1", "ica", 1)
    assert failed["error"] == "it broke"


def test_compare_over_a_glob_of_recordings_writes_tables_per_and_over_recordings(tmp_path):
    model = kinid.load_robot(KNEE)
    for subject, seed in (("A", 0), ("B", 1)):
        recording, _, _ = kinid.simulate(model, 300, seed=seed)
        (tmp_path / subject).mkdir()
        kinid.write_recording(recording, tmp_path / subject / "take1.npz")
    out = tmp_path / "grid"
    argv = ["compare", "--robot", str(KNEE), "--data", str(tmp_path / "*" / "take*.npz")]
    argv += ["--reg", "ae", "--seeds", "1", "--epochs", "2", "--jobs", "2", "--out", str(out)]
    result = CliRunner().invoke(cli, argv)
    assert result.exit_code == 0, result.output
    assert "A-take1: knee_1dof ae seed 0: val_mse" in result.output
    top = {p.name for p in out.iterdir()}
    assert {"grid.json", "table.md", "table.csv", "recordings.csv"} <= top
    assert {"val_mse_per_recording.png", "recordings"} <= top and "errors.csv" not in top
    for subject in ("A-take1", "B-take1"):
        folder = out / "recordings" / subject
        assert {"table.md", "table.csv", "loss_curves.png", "axes_knee_1dof.png"} <= {
            p.name for p in folder.iterdir()
        }
        assert (folder / "runs" / "knee_1dof-ae-0" / "report.json").exists()
    table = (out / "table.md").read_text()
    assert "## Over 2 recordings" in table and "## Per recording" in table
    with (out / "recordings.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["recording"] for r in rows] == ["A-take1", "B-take1"]
    (out / "val_mse_per_recording.png").unlink()
    assert CliRunner().invoke(cli, ["plot", str(out)]).exit_code == 0
    assert (out / "val_mse_per_recording.png").exists()
