"""A grid of identification runs: recordings × models × regularizers × seeds (``kinid compare``).

This module is the grid's public API, gathered from the modules that do each job:

- :mod:`kinid.tools.grid_tasks`: the tasks (:class:`GridTask`, :func:`make_grid`) and
  :func:`run_task`, which runs one of them anywhere (it seeds itself);
- :mod:`kinid.tools.grid_executors`: :func:`run_grid` over any ``concurrent.futures``
  executor, and :func:`grid_executor` (the local pool, a Dask scheduler, a local Dask cluster);
- :mod:`kinid.tools.grid_state`: what ``--out`` holds — ``grid.json``, which runs finished or
  failed — and what a rerun of the same command still has to run (:func:`plan_grid_dir`);
- :mod:`kinid.tools.grid_claims`: the claims that keep two commands on one ``--out`` from
  running a run twice (a lease with a heartbeat, taken over when its holder is gone);
- :mod:`kinid.tools.grid_summary` and :mod:`kinid.tools.grid_outputs`: tables (per recording
  and over recordings), failures and figures (:func:`write_grid_outputs` here writes them one
  command at a time).

:func:`run_compare` does the whole of ``kinid compare`` for a program (e.g. one that starts a
dask-jobqueue cluster, ``examples/slurm_grid.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

from kinid.tools import grid_outputs
from kinid.tools.grid_claims import hold, owner_label
from kinid.tools.grid_executors import (
    check_executor_options,
    describe_elsewhere,
    grid_executor,
    parse_cluster,
    run_grid,
)
from kinid.tools.grid_state import (
    GridMismatchError,
    GridPlan,
    is_finished,
    open_grid_dir,
    plan_grid_dir,
)
from kinid.tools.grid_summary import (
    csv_table,
    failures,
    markdown_table,
    summarize,
    summarize_over_recordings,
)
from kinid.tools.grid_tasks import (
    METRICS,
    GridTask,
    expand_recordings,
    make_grid,
    model_labels,
    recording_labels,
    run_task,
    task_config,
)

__all__ = [
    "METRICS",
    "CompareResult",
    "GridMismatchError",
    "GridPlan",
    "GridTask",
    "check_executor_options",
    "csv_table",
    "describe_elsewhere",
    "expand_recordings",
    "failures",
    "grid_executor",
    "is_finished",
    "make_grid",
    "markdown_table",
    "model_labels",
    "open_grid_dir",
    "parse_cluster",
    "plan_grid_dir",
    "recording_labels",
    "run_compare",
    "run_grid",
    "run_task",
    "summarize",
    "summarize_over_recordings",
    "task_config",
    "write_grid_outputs",
]


@dataclass(frozen=True)
class CompareResult:
    """What :func:`run_compare` did.

    Attributes:
        records: The records of the runs it ran (task order), as :func:`run_task` gives them
            (with ``elsewhere`` for a run another command ran meanwhile, see :func:`run_grid`).
        skipped: The tasks whose finished runs it kept (a rerun of the same grid).
        table: The markdown of ``out/table.md``.
    """

    records: list[dict]
    skipped: list[GridTask]
    table: str


def run_compare(
    tasks: Sequence[GridTask],
    out: str | Path,
    *,
    force: bool = False,
    jobs: int | None = None,
    executor: Executor | None = None,
    progress: Callable[[dict], None] | None = None,
) -> CompareResult:
    """Run a grid into ``out`` and write its tables and figures, as ``kinid compare`` does.

    A rerun with the same tasks and ``out`` runs only the tasks without a finished run there.
    Two at once share the work: each run is claimed before it runs, a run the other holds is
    waited for, and each writes the summary (one at a time) when every run is done, so the
    one that finishes last writes it last.

    Args:
        tasks: The grid (:func:`make_grid` with the same ``out``).
        out: The grid's directory.
        force: Start over in a non-empty ``out``.
        jobs: Processes of the local pool (when ``executor`` is None).
        executor: Any ``concurrent.futures`` executor, e.g. a Dask client's ``get_executor()``.
        progress: Called with each record as its task finishes.

    Raises:
        OutputExistsError: ``out`` cannot be used (:func:`plan_grid_dir`).
        GridMismatchError: ``out`` holds another grid and ``force`` is not given.
    """
    plan = plan_grid_dir(out, tasks, force)
    open_grid_dir(out, tasks, plan)
    records = run_grid(
        plan.pending, jobs=jobs, executor=executor, progress=progress, elsewhere=progress
    )
    return CompareResult(records, plan.finished, write_grid_outputs(out, tasks))


def write_grid_outputs(out: str | Path, tasks: Sequence[GridTask]) -> str:
    """:func:`kinid.tools.grid_outputs.write_grid_outputs`, one command at a time.

    The tables and figures are written while holding the claim of ``out/table.md``, so two
    commands finishing the same grid together do not write the same files at once.
    """
    with hold(Path(out) / "table.md", by=owner_label()):
        return grid_outputs.write_grid_outputs(out, tasks)
