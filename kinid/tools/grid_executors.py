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
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import asdict

from kinid.errors import ConfigError
from kinid.threads import available_cores
from kinid.tools.grid_state import write_failure
from kinid.tools.grid_tasks import GridTask, run_task

__all__ = [
    "CLUSTER_INSTALL",
    "WORKER_CONFIG",
    "check_executor_options",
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
) -> list[dict]:
    """Run every task, ``jobs`` at a time (default: the process's cores); records in task order.

    A task that fails (a kinid error or an unexpected exception in it, or its worker lost for
    good) gives a record with ``error``; the other tasks go on.

    Args:
        tasks: The grid.
        jobs: Worker processes for the default local pool.
        executor: Any :class:`concurrent.futures.Executor` (a Dask client's
            ``get_executor()``) to use instead; it is not shut down.
        progress: Called with each record as its task finishes.
        tick: Called every ``tick_seconds`` while no task finishes (to redraw a clock).
        tick_seconds: See ``tick``.
    """
    if not tasks:
        return []
    own = executor is None
    if own:
        executor = ProcessPoolExecutor(max_workers=min(jobs or available_cores(), len(tasks)))
    records: list[dict | None] = [None] * len(tasks)
    try:
        index: dict[Future, int] = {
            executor.submit(run_task, task): i for i, task in enumerate(tasks)
        }
        pending = set(index)
        while pending:
            done, pending = wait(
                pending, timeout=tick_seconds if tick else None, return_when=FIRST_COMPLETED
            )
            if not done and tick is not None:
                tick()
            for future in sorted(done, key=index.__getitem__):
                i = index[future]
                records[i] = _record(tasks[i], future)
                if progress is not None:
                    progress(records[i])
        return records  # type: ignore[return-value]
    finally:
        if own:
            executor.shutdown(cancel_futures=True)


def _record(task: GridTask, future: Future) -> dict:
    """The future's record, or a failure record when the task never returned one."""
    try:
        return future.result()
    except Exception as exc:  # lost worker, broken pool, unpicklable task...
        message = f"{type(exc).__name__}: {exc}"
        write_failure(task, message, type(exc).__name__)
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
