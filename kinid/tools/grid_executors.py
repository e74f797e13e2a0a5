"""Where a grid's tasks run: a local process pool, or a Dask cluster.

:func:`run_grid` maps :func:`kinid.tools.grid_tasks.run_task` over the tasks with any
:class:`concurrent.futures.Executor` and reports each record as its task finishes (in the order
they finish, not the grid's). :func:`grid_executor` opens the executor a command asked for: the
local pool (the default), an existing Dask scheduler (``--scheduler tcp://HOST:PORT``) or a
``distributed.LocalCluster`` of worker processes (``--cluster local:N``). Dask is an optional
dependency (``pip install "kinid[cluster]"``), imported only when asked for.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import asdict

from kinid.errors import ConfigError
from kinid.threads import available_cores
from kinid.tools.grid_claims import BEATS_PER_LEASE, current_holder, lease_seconds, owner_label
from kinid.tools.grid_state import read_failure, write_failure
from kinid.tools.grid_tasks import GridTask, outcome_elsewhere, run_task

__all__ = [
    "CLUSTER_INSTALL",
    "WORKER_CONFIG",
    "check_executor_options",
    "describe_elsewhere",
    "grid_executor",
    "parse_cluster",
    "run_grid",
]

CLUSTER_INSTALL = 'pip install "kinid[cluster]"'
"""How to install the optional Dask dependency."""
WORKER_CONFIG = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
}
"""Dask settings of the workers kinid starts (``--cluster``).

Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_`` in its workers, which also fixes glibc's mmap
threshold: torch's larger tensors are then mapped and unmapped on every allocation, and a
20-epoch hand run took a third more CPU time (6 s of system time against 0.1 s in the local pool).
Dask's statistical profiler, which samples the running task's stack every 10 ms, is off too (it
doubles the worker's context switches). Workers started elsewhere take the same settings from a
Dask configuration file (the ``distributed:`` section of ``examples/jobqueue.yaml``).
"""


def run_grid(
    tasks: Sequence[GridTask],
    jobs: int | None = None,
    executor: Executor | None = None,
    progress: Callable[[dict], None] | None = None,
    *,
    tick: Callable[[], None] | None = None,
    tick_seconds: float = 0.5,
    elsewhere: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run every task, ``jobs`` at a time (default: the process's cores); records in task order.

    A task that fails (a kinid error or an unexpected exception in it, or its worker lost for
    good) gives a record with ``error``; the other tasks go on.

    Another command running the same grid at the same time (the same ``--out``) is safe: each
    run is claimed before it runs (:mod:`kinid.tools.grid_claims`). A run another process holds
    is skipped while there is other work, then waited for, polling its claim: its outcome is
    read from its directory when that process finishes it (a record with ``elsewhere``, its
    ``host:pid``), and it is run here when that process is gone (``took_over``).

    Args:
        tasks: The grid.
        jobs: Worker processes for the default local pool.
        executor: Any :class:`concurrent.futures.Executor` (a Dask client's
            ``get_executor()``) to use instead; it is not shut down.
        progress: Called with each record of a run that ran here, as its task finishes.
        tick: Called every ``tick_seconds`` while no task finishes (to redraw a clock).
        tick_seconds: See ``tick``.
        elsewhere: Called with each record of a run another process ran meanwhile.
    """
    if not tasks:
        return []
    own = executor is None
    if own:
        executor = ProcessPoolExecutor(max_workers=min(jobs or available_cores(), len(tasks)))
    records: list[dict | None] = [None] * len(tasks)
    by = owner_label()
    before = [read_failure(task) for task in tasks]  # a failure that changes is another's
    poll = min(1.0, lease_seconds() / BEATS_PER_LEASE)
    try:
        index: dict[Future, int] = {}

        def submit(i: int) -> None:
            index[executor.submit(run_task, tasks[i], before=before[i], by=by)] = i

        for i in range(len(tasks)):
            submit(i)
        pending = set(index)
        held: dict[int, str] = {}  # task → the holder of its claim
        while pending or held:
            timeouts = [tick_seconds if tick else None, poll if held else None]
            timeout = min((t for t in timeouts if t is not None), default=None)
            done, pending = (
                wait(pending, timeout=timeout, return_when=FIRST_COMPLETED)
                if pending
                else (set(), set())
            )
            if not pending and not done:
                time.sleep(timeout or poll)
            if not done and tick is not None:
                tick()
            for future in sorted(done, key=index.__getitem__):
                i = index.pop(future)
                record = _record(tasks[i], future, by)
                if "held" in record:
                    held[i] = record["held"]
                    continue
                records[i] = record
                callback = elsewhere if "elsewhere" in record else progress
                if callback is not None:
                    callback(record)
            for i in list(held):
                record = outcome_elsewhere(tasks[i], before[i])
                if record is not None:
                    del held[i]
                    records[i] = record
                    if elsewhere is not None:
                        elsewhere(record)
                elif current_holder(tasks[i].out) is None:  # released, or its holder is gone
                    del held[i]
                    submit(i)
                    pending = set(index)
        return records  # type: ignore[return-value]
    finally:
        if own:
            executor.shutdown(cancel_futures=True)


def describe_elsewhere(records: Sequence[dict]) -> list[str]:
    """One line each about the runs that other processes held, from :func:`run_grid`'s records.

    ``2 runs were running in another process (node7:4121); waited for them`` and
    ``1 run was claimed by a process that is gone (node3:977); ran it here``.
    """
    lines = []
    for key, what, done in (
        ("elsewhere", "running in another process", "waited for"),
        ("took_over", "claimed by a process that is gone", "ran"),
    ):
        found = [r[key] for r in records if r and key in r]
        if found:
            one = len(found) == 1
            lines.append(
                f"{len(found)} run{'' if one else 's'} {'was' if one else 'were'} {what} "
                f"({', '.join(dict.fromkeys(found))}); {done} {'it' if one else 'them'}"
                + (" here" if key == "took_over" else "")
            )
    return lines


def _record(task: GridTask, future: Future, by: str | None = None) -> dict:
    """The future's record, or a failure record when the task never returned one."""
    try:
        return future.result()
    except Exception as exc:  # lost worker, broken pool, unpicklable task...
        message = f"{type(exc).__name__}: {exc}"
        write_failure(task, message, type(exc).__name__, by=by)
        return {"task": asdict(task), "error": message, "error_type": type(exc).__name__}


def parse_cluster(spec: str) -> int:
    """The worker count of a ``--cluster`` value ``local:N``.

    Raises:
        ConfigError: Anything else.
    """
    match = re.fullmatch(r"local:(\d+)", spec.strip())
    if match is None or int(match.group(1)) < 1:
        raise ConfigError(
            f"--cluster {spec!r}: expected local:N (N ≥ 1 worker processes on this machine), "
            "e.g. local:4; for a cluster started elsewhere use --scheduler tcp://HOST:PORT"
        )
    return int(match.group(1))


def _distributed(option: str):
    try:
        import distributed
    except ImportError as exc:
        raise ConfigError(
            f"{option} needs Dask distributed, which is not installed; install it with "
            f"`{CLUSTER_INSTALL}` (or `pip install distributed`)"
        ) from exc
    return distributed


def check_executor_options(
    *, jobs: int | None = None, scheduler: str | None = None, cluster: str | None = None
) -> None:
    """Check the choice of executor before any work (:func:`grid_executor` takes the same).

    Raises:
        ConfigError: More than one of them given, a malformed ``cluster``, or Dask needed and
            not installed.
    """
    options = (("--jobs", jobs), ("--scheduler", scheduler), ("--cluster", cluster))
    given = [name for name, value in options if value is not None]
    if len(given) > 1:
        raise ConfigError(
            f"{' and '.join(given)} exclude each other: --jobs is the local process pool, "
            "--scheduler an existing Dask cluster, --cluster local:N a local Dask cluster"
        )
    if cluster is not None:
        parse_cluster(cluster)
    if given and given[0] != "--jobs":
        _distributed(given[0])


@contextmanager
def grid_executor(
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    cluster: str | None = None,
    timeout: float = 30.0,
) -> Iterator[tuple[Executor | None, str]]:
    """Open the executor of a grid: ``(executor, description)``, closed on exit.

    Args:
        jobs: Processes of the local pool (the default; its executor is None: :func:`run_grid`
            makes the pool).
        scheduler: Address of a running Dask scheduler (``tcp://HOST:PORT``).
        cluster: ``local:N``: start a ``distributed.LocalCluster`` of N worker processes,
            one thread each, for the grid's time.
        timeout: Seconds to wait for ``scheduler`` to answer.

    Raises:
        ConfigError: More than one of them given, a malformed ``cluster``, Dask not installed,
            or a scheduler that does not answer.
    """
    check_executor_options(jobs=jobs, scheduler=scheduler, cluster=cluster)
    if scheduler is None and cluster is None:
        yield None, f"{jobs or available_cores()} local processes"
        return
    if cluster is not None:
        workers = parse_cluster(cluster)
        distributed = _distributed("--cluster")
        import dask

        with dask.config.set(WORKER_CONFIG):
            local = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
        try:
            with distributed.Client(local) as client:
                yield client.get_executor(pure=False), f"a local Dask cluster of {workers} workers"
        finally:
            local.close()
        return
    distributed = _distributed("--scheduler")
    try:
        client = distributed.Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(
            f"--scheduler {scheduler}: no Dask scheduler answers there ({type(exc).__name__}: "
            f"{exc}); start one (dask scheduler, or a dask-jobqueue cluster) and pass its "
            "address, tcp://HOST:PORT"
        ) from exc
    with client:
        count = len(client.nthreads())
        yield client.get_executor(pure=False), f"Dask scheduler {scheduler} ({count} workers now)"
