"""Grids on Dask distributed: a real LocalCluster of worker processes on this machine, no mocks.

The pool and the cluster must give the same runs bit for bit (each task seeds itself); a
failing task stays a failure of that task; a worker killed mid-grid costs nothing but time.
"""

from __future__ import annotations

import json
import os
import py_compile
import signal
import sys
import time
from pathlib import Path

import dask
import distributed
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import ConfigError
from kinid.tools.grid import (
    check_executor_options,
    failures,
    grid_executor,
    make_grid,
    run_grid,
)
from kinid.tools.grid_executors import WORKER_CONFIG

from .conftest import KNEE, REPO

TINY = {"epochs": 3, "warmup_epochs": 1, "refine": False}


def _cluster(workers: int = 2) -> distributed.LocalCluster:
    # kinid's worker settings; Dask's defaults would also leak MALLOC_TRIM_THRESHOLD_ into this
    # process's environment, slowing every later subprocess of the suite
    with dask.config.set(WORKER_CONFIG):
        return distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )


@pytest.fixture(scope="module")
def take(tmp_path_factory) -> Path:
    recording, _, _ = kinid.simulate(kinid.load_robot(KNEE), 300, seed=0)
    path = tmp_path_factory.mktemp("subjects") / "A" / "take1.npz"
    path.parent.mkdir()
    kinid.write_recording(recording, path)
    return path


def _report(task) -> dict:
    return json.loads((Path(task.out) / "report.json").read_text())


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_pool_and_local_cluster_give_the_same_runs_and_a_failure_stays_in_its_task(tmp_path, take):
    missing = take.parent.parent / "Z" / "take1.npz"  # same stem: labels A-take1, Z-take1

    def grid(out):
        return make_grid([KNEE], [take, missing], ["ae"], 2, tmp_path / out, config=TINY)

    pool_tasks, dask_tasks = grid("pool"), grid("dask")
    assert len({t.out for t in pool_tasks}) == 4
    pool = run_grid(pool_tasks, jobs=1)
    seen = []
    with grid_executor(cluster="local:2") as (executor, where):  # kinid's LocalCluster
        assert where == "a local Dask cluster of 2 workers"
        records = run_grid(dask_tasks, executor=executor, progress=seen.append)
    assert len(seen) == 4
    for records_ in (pool, records):
        assert [("error" in r) for r in records_] == [False, False, True, True]
        assert "take1.npz" in records_[2]["error"]
    for a, b in zip(pool_tasks[:2], dask_tasks[:2], strict=True):
        ra, rb = _report(a), _report(b)
        assert ra["metrics"] == rb["metrics"]  # bit for bit: the same floats
        assert ra["joints"] == rb["joints"]
    failed = failures(dask_tasks)
    assert [(f["recording"], f["seed"]) for f in failed] == [("Z-take1", 0), ("Z-take1", 1)]
    assert all(f["type"] == "DataError" for f in failed)
    assert (Path(dask_tasks[2].out) / "error.json").exists()


def test_an_unexpected_exception_in_a_task_is_a_failure_of_that_task(tmp_path, take):
    tasks = make_grid([KNEE], take, ["ae"], 1, tmp_path, config=TINY, read={"bogus": 1})
    (record,) = run_grid(tasks, jobs=1)
    assert record["error_type"] == "TypeError" and "bogus" in record["error"]
    written = json.loads((Path(tasks[0].out) / "error.json").read_text())
    assert "Traceback" in written["traceback"]


def test_executor_options_are_checked_and_dask_is_optional(monkeypatch):
    with pytest.raises(ConfigError, match="exclude each other"):
        check_executor_options(jobs=2, cluster="local:2")
    with pytest.raises(ConfigError, match="expected local:N"):
        check_executor_options(cluster="local:zero")
    with pytest.raises(ConfigError, match="no Dask scheduler answers"):
        with grid_executor(scheduler="tcp://127.0.0.1:9", timeout=0.5):
            pass
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(ConfigError, match=r"kinid\[cluster\]"):
        check_executor_options(scheduler="tcp://127.0.0.1:8786")
    result = CliRunner().invoke(
        cli,
        ["compare", "--robot", str(KNEE), "--data", "x.npz", "--cluster", "local:2"]
        + ["--out", "unused"],
    )
    assert result.exit_code != 0 and 'pip install "kinid[cluster]"' in result.output


def test_the_jobqueue_example_compiles_and_its_command_is_a_valid_compare(tmp_path):
    py_compile.compile(str(REPO / "examples" / "slurm_grid.py"), doraise=True)
    import yaml

    config = yaml.safe_load((REPO / "examples" / "jobqueue.yaml").read_text())
    for system in ("slurm", "pbs"):
        assert config["jobqueue"][system]["cores"] == 1
        assert config["jobqueue"][system]["processes"] == 1
    flat = {
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": (
            config["distributed"]["nanny"]["pre-spawn-environ"]["MALLOC_TRIM_THRESHOLD_"]
        ),
        "distributed.worker.profile.enabled": config["distributed"]["worker"]["profile"]["enabled"],
    }
    assert flat == WORKER_CONFIG  # the example's workers are set up as kinid's local ones
    sys.path.insert(0, str(REPO / "examples"))
    try:
        import slurm_grid  # dask_jobqueue is imported only when a cluster starts
    finally:
        sys.path.remove(str(REPO / "examples"))
    args = slurm_grid.parse_args(
        ["--robot", str(KNEE), "--data", "subjects/*/take*.npz", "--out", str(tmp_path)]
    )
    argv = slurm_grid.kinid_command(args, "tcp://10.0.0.1:8786")
    assert argv[:2] == ["kinid", "compare"]
    from kinid.cli.compare import compare

    context = compare.make_context("compare", argv[2:])  # parses, runs nothing
    assert context.params["scheduler"] == "tcp://10.0.0.1:8786"
    assert context.params["data"] == ("subjects/*/take*.npz",)


@pytest.mark.slow
def test_a_worker_killed_mid_grid_is_replaced_and_every_run_finishes(tmp_path, take):
    tasks = make_grid([KNEE], take, ["ae"], 4, tmp_path, config={**TINY, "epochs": 20})
    killed = []
    with _cluster() as cluster, distributed.Client(cluster) as client:
        pids = client.run(os.getpid)

        def kill_a_busy_worker(record):
            if killed:
                return
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                busy = [w for w, keys in client.processing().items() if keys and w in pids]
                if busy:
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append(busy[0])
                    return
                time.sleep(0.05)

        records = run_grid(
            tasks, executor=client.get_executor(pure=False), progress=kill_a_busy_worker
        )
        client.wait_for_workers(2, timeout=60)  # the nanny restarted it
        assert set(client.run(os.getpid).values()) != set(pids.values())
    assert killed
    assert all("error" not in r for r in records), records
    assert all((Path(t.out) / "report.json").exists() for t in tasks)


@pytest.mark.slow
def test_compare_on_a_running_scheduler_with_a_glob_of_recordings(tmp_path, take):
    other = take.parent.parent / "B" / "take1.npz"
    other.parent.mkdir(exist_ok=True)
    recording, _, _ = kinid.simulate(kinid.load_robot(KNEE), 300, seed=1)
    kinid.write_recording(recording, other)
    out = tmp_path / "grid"
    argv = ["compare", "--robot", str(KNEE), "--data", str(take.parent.parent / "*" / "take*.npz")]
    argv += ["--reg", "ae", "--seeds", "2", "--epochs", "2", "--out", str(out)]
    with _cluster() as cluster:  # a cluster started elsewhere, as dask-jobqueue's would be
        result = CliRunner().invoke(cli, [*argv, "--scheduler", cluster.scheduler_address])
    assert result.exit_code == 0, result.output
    assert f"on Dask scheduler {cluster.scheduler_address} (2 workers now)" in result.output
    assert "4/4 done, 0 failed" in result.output
    assert {"A-take1", "B-take1"} == {p.name for p in (out / "recordings").iterdir()}
    assert (out / "val_mse_per_recording.png").exists()


def test_an_unreachable_scheduler_is_one_line_and_leaves_no_out_directory(monkeypatch, tmp_path):
    import functools

    import kinid.tools.grid as grid

    monkeypatch.setattr(grid, "grid_executor", functools.partial(grid_executor, timeout=0.5))
    data = tmp_path / "take.npz"
    recording, _, _ = kinid.simulate(kinid.load_robot(KNEE), 50, seed=0)
    kinid.write_recording(recording, data)
    out = tmp_path / "grid"
    result = CliRunner().invoke(
        cli,
        ["compare", "--robot", str(KNEE), "--data", str(data), "--scheduler", "tcp://127.0.0.1:9"]
        + ["--out", str(out), "--seeds", "1", "-q"],
    )
    assert result.exit_code == 1
    assert result.output.count("\n") == 1 and "no Dask scheduler answers" in result.output
    assert not out.exists()
