"""Two commands on one --out: runs are claimed (a lease with a heartbeat), never run twice."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

import kinid
from kinid.atomic import OutputExistsError, current_umask
from kinid.errors import ConfigError
from kinid.tools.grid import GridMismatchError, GridTask, is_finished, make_grid, run_task
from kinid.tools.grid_claims import (
    LEASE_ENV,
    Claim,
    Holder,
    claim_path,
    current_holder,
    lease_seconds,
    try_claim,
)
from kinid.tools.grid_state import TASK_FILE, open_grid_dir, plan_grid_dir, ran_by

from .conftest import KNEE

TINY = {"epochs": 2, "warmup_epochs": 1, "refine": False}
KINID = Path(sys.executable).with_name("kinid")


@pytest.fixture(scope="module")
def take(tmp_path_factory) -> Path:
    recording, _, _ = kinid.simulate(kinid.load_robot(KNEE), 300, seed=0)
    path = tmp_path_factory.mktemp("claims") / "take.npz"
    kinid.write_recording(recording, path)
    return path


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def _fake_claim(target: Path, *, host: str, pid: int, age: float, lease: float = 2.0) -> Path:
    """A claim file as another process left it, its last heartbeat ``age`` seconds ago."""
    path = claim_path(target)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {"host": host, "pid": pid, "by": f"{host}:{pid}", "token": "old", "lease_s": lease}
    path.write_text(json.dumps(body))
    then = time.time() - age
    os.utime(path, (then, then))
    return path


def test_a_claim_is_exclusive_until_released(tmp_path):
    run = tmp_path / "runs" / "knee-ae-0"
    first = try_claim(run, by="login1:100", lease=30)
    assert isinstance(first, Claim) and claim_path(run).name == ".knee-ae-0.claim"
    with first:
        second = try_claim(run, by="login1:200", lease=30)
        assert isinstance(second, Holder) and second.live()
        assert second.label == "login1:100" and second.pid == os.getpid()
        assert current_holder(run).token == first.info["token"]
    assert not claim_path(run).exists() and current_holder(run) is None
    again = try_claim(run, lease=30)
    assert isinstance(again, Claim) and again.took_over is None
    again.release()


def test_the_heartbeat_keeps_a_claim_alive_past_its_lease(tmp_path):
    run = tmp_path / "knee-ae-0"
    claim = try_claim(run, lease=0.5)
    with claim:
        time.sleep(1.5)  # three leases: held only because the thread beats
        holder = current_holder(run)
        assert holder is not None and holder.age < 0.5
        assert isinstance(try_claim(run, lease=0.5), Holder)
    silent = try_claim(run, lease=0.5)  # never started: no heartbeat
    time.sleep(0.8)
    assert current_holder(run) is None
    taken = try_claim(run, lease=0.5)
    assert isinstance(taken, Claim) and taken.took_over.token == silent.info["token"]
    assert not silent.held() and taken.held()
    silent.release()  # lost: it must not remove the new holder's claim
    assert claim_path(run).exists() and taken.held()
    taken.release()


def test_an_expired_claim_is_taken_over_by_age_or_dead_pid(tmp_path):
    far = tmp_path / "far"  # another host: only its heartbeat's age tells
    _fake_claim(far, host="node-gone", pid=os.getpid(), age=1.0, lease=5.0)
    assert isinstance(try_claim(far, lease=5), Holder)
    _fake_claim(far, host="node-gone", pid=os.getpid(), age=6.0, lease=5.0)
    taken = try_claim(far, by="here:1", lease=5)
    assert isinstance(taken, Claim) and taken.took_over.label == "node-gone:" + str(os.getpid())
    taken.release()
    near = tmp_path / "near"  # this host, its process gone: expired at once
    _fake_claim(near, host=socket.gethostname(), pid=_dead_pid(), age=0.0, lease=600.0)
    assert current_holder(near) is None
    assert isinstance(try_claim(near), Claim)
    alive = tmp_path / "alive"  # this host, its process alive: held
    _fake_claim(alive, host=socket.gethostname(), pid=os.getpid(), age=0.0, lease=600.0)
    assert isinstance(try_claim(alive), Holder)
    boxed = tmp_path / "boxed"  # this host name, another container's pid namespace: its age tells
    path = _fake_claim(boxed, host=socket.gethostname(), pid=_dead_pid(), age=0.0, lease=600.0)
    path.write_text(json.dumps({**json.loads(path.read_text()), "pidns": "elsewhere"}))
    assert current_holder(boxed) is not None
    assert not list(tmp_path.glob("*.break-*"))  # the takeover markers are cleaned up


def test_the_lease_time_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv(LEASE_ENV, "2.5")
    assert lease_seconds() == 2.5
    monkeypatch.setenv(LEASE_ENV, "soon")
    with pytest.raises(ConfigError, match=r"KINID_GRID_LEASE_S='soon': expected a number"):
        lease_seconds()


def test_a_claimed_run_is_not_run_and_a_gone_holders_run_is(take, tmp_path):
    (task,) = make_grid([KNEE], take, ["ae"], 1, tmp_path / "grid", config=TINY)
    with try_claim(task.out, by="node7:4121"):
        record = run_task(task)  # returns at once: no identification
    assert record["held"] == "node7:4121" and not Path(task.out).exists()
    _fake_claim(Path(task.out), host=socket.gethostname(), pid=_dead_pid(), age=0.0)
    record = run_task(task, by="login1:9")
    assert "metrics" in record and record["took_over"].startswith(socket.gethostname())
    assert is_finished(task) and ran_by(task) == "login1:9"
    assert not claim_path(task.out).exists()
    again = run_task(task)  # finished meanwhile: its outcome is read, not run again
    assert again["elsewhere"] == "login1:9" and again["metrics"] == record["metrics"]


def test_two_commands_creating_one_grid_agree_on_it(take, tmp_path):
    out = tmp_path / "grid"
    tasks = make_grid([KNEE], take, ["ae"], 2, out, config=TINY)
    first, second = plan_grid_dir(out, tasks, False), plan_grid_dir(out, tasks, False)
    assert first.fresh and second.fresh  # both saw an empty --out
    open_grid_dir(out, tasks, first)
    (out / "runs").mkdir()
    open_grid_dir(out, tasks, second)  # the same grid: carries on, deletes nothing
    assert (out / "runs").is_dir() and json.loads((out / "grid.json").read_text())
    assert stat.S_IMODE((out / "grid.json").stat().st_mode) == 0o666 & ~current_umask()
    other = make_grid([KNEE], take, ["ae"], 3, out / "x", config=TINY)
    with pytest.raises(GridMismatchError, match="another command just started it"):
        open_grid_dir(out, other, plan_grid_dir(tmp_path / "empty", other, False))


def test_force_refuses_a_grid_another_command_is_running(take, tmp_path):
    out = tmp_path / "grid"
    tasks = make_grid([KNEE], take, ["ae"], 2, out, config=TINY)
    open_grid_dir(out, tasks, plan_grid_dir(out, tasks, False))
    with try_claim(tasks[1].out, by="node7:4121"):
        with pytest.raises(OutputExistsError, match=r"running this grid now \(node7:4121\)"):
            plan_grid_dir(out, tasks, True)
    assert plan_grid_dir(out, tasks, True).fresh


def _compare(take: Path, out: Path, seeds: int, epochs: int) -> list[str]:
    argv = [str(KINID), "compare", "--robot", str(KNEE), "--data", str(take), "--reg", "ae"]
    return argv + ["--seeds", str(seeds), "--epochs", str(epochs), "--jobs", "1", "--out", str(out)]


def _start(argv: list[str], lease: float) -> subprocess.Popen:
    env = {**os.environ, LEASE_ENV: str(lease), "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        argv,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _grid_tasks(out: Path) -> list[GridTask]:
    return [GridTask(**task) for task in json.loads((out / "grid.json").read_text())]


def _ran_here(stderr: str) -> list[int]:
    """The seeds a command's progress lines say it ran."""
    return [int(s) for s in re.findall(r"\] knee_1dof ae seed (\d+): val_mse", stderr)]


@pytest.mark.slow
def test_two_commands_at_once_share_a_grid_and_run_each_run_once(take, tmp_path):
    out = tmp_path / "grid"
    argv = _compare(take, out, seeds=4, epochs=2)
    both = [_start(argv, lease=10) for _ in range(2)]
    outputs = [p.communicate(timeout=300) for p in both]
    for process, (_, err) in zip(both, outputs, strict=True):
        assert process.returncode == 0, err
    ran = [_ran_here(err) for _, err in outputs]
    assert sorted(ran[0] + ran[1]) == [0, 1, 2, 3], outputs  # each run ran exactly once
    tasks = _grid_tasks(out)
    host = socket.gethostname()
    for task in tasks:
        assert is_finished(task)
        who = [i for i in (0, 1) if task.seed in ran[i]]
        assert ran_by(task) == f"{host}:{both[who[0]].pid}"
        assert not claim_path(task.out).exists()
    for mine, (_, err) in enumerate(outputs):  # the other's runs: waited for, or kept
        other = both[1 - mine].pid
        kept = re.search(r"(\d) of 4 runs finished before and are kept", err)
        waited = re.search(
            rf"(\d) runs? (was|were) running in another process \({host}:{other}\)", err
        )
        count = (int(kept.group(1)) if kept else 0) + (int(waited.group(1)) if waited else 0)
        assert count == len(ran[1 - mine]), err
    table = (out / "table.md").read_text()
    assert re.search(r"\| knee_1dof \| ae \| 4 \|", table), table
    assert list(out.rglob(".*")) == []  # no claim, staging folder or temporary file left


@pytest.mark.slow  # two commands of a few seconds' run each
def test_a_killed_commands_run_is_taken_over_when_its_lease_expires(take, tmp_path):
    out = tmp_path / "grid"
    argv = _compare(take, out, seeds=1, epochs=40)
    victim = _start(argv, lease=2)
    claim = claim_path(out / "runs" / "knee_1dof-ae-0")
    deadline = time.monotonic() + 120
    while not claim.exists() and victim.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert claim.exists(), victim.communicate()
    time.sleep(0.5)  # well into the run
    os.killpg(victim.pid, signal.SIGKILL)  # the job and its workers, as a scheduler kills it
    victim.communicate()
    held = json.loads(claim.read_text())
    held["host"] = "node-gone"  # as if on another node: only the lease can free it
    held["by"] = "node-gone:" + held["by"].rpartition(":")[2]
    claim.write_text(json.dumps(held))  # its heartbeat: now
    start = time.monotonic()
    rerun = _start(argv, lease=2)
    _, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, err
    assert time.monotonic() - start > 2.0
    assert f"1 run was claimed by a process that is gone ({held['by']}); ran it here" in err
    tasks = _grid_tasks(out)
    assert all(is_finished(t) for t in tasks)
    assert {ran_by(t) for t in tasks} == {f"{socket.gethostname()}:{rerun.pid}"}
    assert json.loads((Path(tasks[0].out) / TASK_FILE).read_text())["seed"] == 0
    assert re.search(r"\| knee_1dof \| ae \| 1 \|", (out / "table.md").read_text())
