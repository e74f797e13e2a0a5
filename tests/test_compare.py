"""The comparison grid: tasks, parallel runs, tables, figures, `kinid compare` / `kinid plot`."""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor

import pytest
import torch
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.tools.grid import GridTask, make_grid, markdown_table, run_grid, summarize

from .conftest import REPO


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, _, _ = kinid.simulate(model, 300, seed=0)
    path = tmp_path_factory.mktemp("data") / "knee.npz"
    kinid.write_recording(recording, path)
    return path


def test_grid_is_every_combination_with_unique_directories(tmp_path, data):
    robots = [REPO / "models" / "knee_1dof.urdf", REPO / "models" / "knee_2dof.xml"]
    tasks = make_grid(robots, data, ["ae", "ica"], 3, tmp_path, config={"epochs": 1})
    assert len(tasks) == 12 and len({t.out for t in tasks}) == 12
    assert {t.cell for t in tasks} == {
        (m, r) for m in ("knee_1dof", "knee_2dof") for r in ("ae", "ica")
    }
    again = GridTask(**json.loads(json.dumps(tasks[0].__dict__)))  # plain data: JSON round trip
    assert again == tasks[0]


def test_grid_runs_on_any_executor_and_a_failure_stays_in_its_cell(tmp_path, data):
    robots = [
        REPO / "models" / "knee_1dof.urdf",
        REPO / "models" / "hand.urdf",
    ]  # hand: wrong bodies
    tasks = make_grid(robots, data, ["ae"], 2, tmp_path, config={"epochs": 2, "warmup_epochs": 1})
    threads = torch.get_num_threads()
    try:
        with ThreadPoolExecutor(2) as pool:
            records = run_grid(tasks, executor=pool)
    finally:
        torch.set_num_threads(threads)
    assert [("error" in r) for r in records] == [False, False, True, True]
    assert "data body not in model" in records[2]["error"]
    rows = {(r["model"], r["reg"]): r for r in summarize(tasks)}
    knee = rows[("knee_1dof", "ae")]
    assert knee["runs"] == 2 and knee["failed"] == 0 and math.isfinite(knee["val_mse_mean"])
    assert rows[("hand", "ae")]["runs"] == 0 and rows[("hand", "ae")]["failed"] == 2
    table = markdown_table(summarize(tasks), reference={("knee_1dof", "ae"): 4.5e-3})
    assert "| knee_1dof | ae | 2 |" in table and "0.0045" in table


def test_compare_and_plot_commands(tmp_path, data):
    out = tmp_path / "grid"
    result = CliRunner().invoke(
        cli,
        [
            "compare",
            "--robot",
            str(REPO / "models" / "knee_1dof.urdf"),
            "--data",
            str(data),
            "--reg",
            "ae",
            "--reg",
            "ica",
            "--seeds",
            "2",
            "--jobs",
            "2",
            "--epochs",
            "2",
            "-E",
            "hidden=16,8",
            "--out",
            str(out),
            "-q",
        ],
    )
    assert result.exit_code == 0, result.output
    for run in (out / "runs").iterdir():
        report = json.loads((run / "report.json").read_text())
        assert report["config"]["encoder_options"] == {"hidden": "16,8"}
        assert report["encoder"]["options"]["hidden"] == [16, 8]
    names = {p.name for p in out.iterdir()}
    assert {
        "grid.json",
        "table.md",
        "table.csv",
        "loss_curves.png",
        "axes_knee_1dof.png",
        "angles_knee_1dof.png",
        "runs",
    } <= names
    assert len(list((out / "runs").iterdir())) == 4
    (out / "loss_curves.png").unlink()
    assert CliRunner().invoke(cli, ["plot", str(out)]).exit_code == 0
    assert (out / "loss_curves.png").exists()
    refused = CliRunner().invoke(
        cli, ["compare", "--robot", "x.urdf", "--data", str(data), "--out", str(out)]
    )
    assert refused.exit_code != 0 and "not empty" in refused.output
    bad = CliRunner().invoke(cli, ["plot", str(tmp_path)])
    assert bad.exit_code != 0 and "no report.json or grid.json" in bad.output
