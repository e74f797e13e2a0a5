r"""Run a ``kinid compare`` grid on a SLURM (or PBS) cluster through dask-jobqueue.

Each batch job is one Dask worker: one process, one thread, one core (an identification run is
single-threaded; a grid is parallel across runs). The script starts the workers as batch jobs,
then either runs the grid itself through kinid's API (the default) or prints the
``kinid compare --scheduler ...`` command to run from another shell while it keeps the workers
up (``--print-command``). Rerunning the same grid into the same ``--out`` runs only what did not
finish, so a grid cut short by a walltime is finished by running the script again.

Needs, on the login node that runs it: ``pip install "kinid[cluster]" dask-jobqueue``; the
workers run the same Python (``sys.executable``), so the environment and ``--out`` must be on a
filesystem the compute nodes share. Site settings (queue, account, memory, module loads) can go
in ``~/.config/dask/jobqueue.yaml`` instead of the options below: copy ``jobqueue.yaml`` from
next to this file; its ``distributed:`` section also spares the workers about a quarter of
their CPU time (see :data:`kinid.tools.grid_executors.WORKER_CONFIG`).

    python examples/slurm_grid.py --robot models/knee_1dof.urdf --robot models/knee_2dof.xml \
        --data 'subjects/*/take*.npz' --seeds 3 --out knee-grid --jobs 20 \
        --queue short --account myproject --walltime 02:00:00
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

GRID_DEFAULTS = {"epochs": 300, "encoder": "mlp", "init": "auto", "refine": False}
WORKER_ENVIRONMENT = [
    # torch and BLAS on one thread (kinid sets torch's itself; this covers the libraries)
    "export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1",
    # no statistical profiler sampling each run's stack (kinid's WORKER_CONFIG; the other
    # setting there, no MALLOC_TRIM_THRESHOLD_, cannot be said in the environment: it is in
    # the `distributed:` section of jobqueue.yaml)
    "export DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False",
]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The script's options: the grid's (as for ``kinid compare``) and the batch jobs'."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    grid = parser.add_argument_group("the grid (as for kinid compare)")
    grid.add_argument("--robot", action="append", required=True, help="model (repeatable)")
    grid.add_argument("--data", action="append", required=True, help="recording or glob")
    grid.add_argument("--reg", action="append", help="regularizer (default: ae, ica, vae)")
    grid.add_argument("--seeds", type=int, default=3)
    grid.add_argument("--epochs", type=int, default=GRID_DEFAULTS["epochs"])
    grid.add_argument("--out", required=True)
    grid.add_argument("--force", action="store_true", help="start the grid over")
    batch = parser.add_argument_group("the batch jobs (one Dask worker each)")
    batch.add_argument("--system", choices=["slurm", "pbs"], default="slurm")
    batch.add_argument("--jobs", type=int, default=10, help="batch jobs (= workers) to start")
    batch.add_argument("--queue", default=None, help="partition / queue (else jobqueue.yaml)")
    batch.add_argument("--account", default=None, help="account to charge (else jobqueue.yaml)")
    batch.add_argument(
        "--memory", default=None, help="memory per job (else jobqueue.yaml, else 4GiB)"
    )
    batch.add_argument("--walltime", default=None, help="walltime per job (else jobqueue.yaml)")
    batch.add_argument("--interface", default=None, help="network interface, e.g. ib0")
    parser.add_argument(
        "--print-command",
        action="store_true",
        help="print the kinid compare --scheduler command and keep the workers up until Ctrl-C",
    )
    return parser.parse_args(argv)


def kinid_command(args: argparse.Namespace, address: str) -> list[str]:
    """The ``kinid compare`` command line of the grid, on the scheduler at ``address``."""
    command = ["kinid", "compare"]
    for robot in args.robot:
        command += ["--robot", robot]
    for data in args.data:
        command += ["--data", data]
    for reg in args.reg or []:
        command += ["--reg", reg]
    command += ["--seeds", str(args.seeds), "--epochs", str(args.epochs), "--out", args.out]
    command += ["--scheduler", address] + (["--force"] if args.force else [])
    return command


def start_cluster(args: argparse.Namespace):
    """A dask-jobqueue cluster of ``args.jobs`` single-core, single-process workers.

    What the command line leaves out comes from ``jobqueue.yaml`` (dask's configuration), with
    a fallback for the memory; a run needs one core and one process whatever the file says.
    """
    import dask
    from dask_jobqueue import PBSCluster, SLURMCluster

    section = f"jobqueue.{args.system}"
    prologue = list(dask.config.get(f"{section}.job-script-prologue", None) or [])
    for line in WORKER_ENVIRONMENT:
        if line.split("=")[0] not in "\n".join(prologue):
            prologue.append(line)
    options = {
        "cores": 1,  # threads per job: one run at a time, on one thread
        "processes": 1,  # one worker process per job
        "memory": args.memory or dask.config.get(f"{section}.memory", None) or "4GiB",
        "job_script_prologue": prologue,
        "python": sys.executable,  # the default: the workers need this very environment
    }
    if not dask.config.get(f"{section}.local-directory", None):
        options["local_directory"] = "$TMPDIR"  # node-local scratch for Dask's own files
    for name in ("queue", "account", "walltime", "interface"):
        if getattr(args, name) is not None:
            options[name] = getattr(args, name)
    cluster_class = SLURMCluster if args.system == "slurm" else PBSCluster
    cluster = cluster_class(**options)
    cluster.scale(jobs=args.jobs)
    return cluster


def main(argv: list[str] | None = None) -> int:
    """Start the workers, run the grid (or print its command); 1 when a run failed."""
    args = parse_args(argv)
    from distributed import Client

    from kinid.cli.progress import GridProgress
    from kinid.tools.grid import (
        expand_recordings,
        make_grid,
        model_labels,
        plan_grid_dir,
        run_compare,
    )

    cluster = start_cluster(args)
    try:
        print(cluster.job_script(), file=sys.stderr)  # what each batch job runs
        if args.print_command:
            print(shlex.join(kinid_command(args, cluster.scheduler_address)))
            print("the workers stay up until Ctrl-C", file=sys.stderr)
            try:
                while True:
                    time.sleep(60)
            except KeyboardInterrupt:
                return 0
        regs = args.reg or ["ae", "ica", "vae"]
        paths = expand_recordings(args.data)
        tasks = make_grid(
            args.robot,
            paths,
            regs,
            args.seeds,
            args.out,
            labels=model_labels(args.robot),
            config={**GRID_DEFAULTS, "epochs": args.epochs},
        )
        plan = plan_grid_dir(args.out, tasks, args.force)
        progress = GridProgress(
            len(plan.pending), skipped=len(plan.finished), show_recording=len(paths) > 1
        )
        with Client(cluster.scheduler_address) as client:
            result = run_compare(
                tasks,
                args.out,
                force=args.force,
                executor=client.get_executor(pure=False),
                progress=progress,
            )
        progress.close()
        print(result.table)
        return 1 if any("error" in r for r in result.records) else 0
    finally:
        cluster.close()


if __name__ == "__main__":
    sys.exit(main())
