"""The Table I grid on the local process pool and on a Dask LocalCluster: same results, cost.

The grid of ``benchmarks/bench_identify.py``'s Table I — the real hand of
``../shared/data/hand_testbench`` (``hand_init.xml`` + ``poses.npz``), each regularizer, several
seeds, the autoencoder alone from the file's geometry — runs once on the local pool
(``--workers`` processes) and once on a ``distributed.LocalCluster`` of as many worker
processes (one thread each). Every run's report metrics must be the same bit for bit (each task
seeds itself); the script prints the wall time of each executor and the cluster's overhead, and
exits 1 when a metric differs.

    python benchmarks/bench_grid_dask.py [--epochs 300] [--seeds 3] [--workers 2]
    python benchmarks/bench_grid_dask.py --epochs 2 --seeds 1 --regs ae   # a smoke run
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HAND = REPO.parent / "shared" / "data" / "hand_testbench"


def _metrics(task) -> dict:
    return json.loads((Path(task.out) / "report.json").read_text())["metrics"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=300)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument(
        "--models", nargs="+", type=Path, default=[HAND / "hand_init.xml"], help="model files"
    )
    parser.add_argument("--regs", nargs="+", default=["ae", "ica", "vae"])
    parser.add_argument("--data", type=Path, default=HAND / "poses.npz")
    parser.add_argument("--workers", type=int, default=2, help="pool processes = Dask workers")
    args = parser.parse_args()

    import torch

    from kinid.cli.progress import GridProgress
    from kinid.tools.grid import grid_executor, make_grid, model_labels, run_grid

    torch.set_num_threads(1)
    out = Path(tempfile.mkdtemp(prefix="kinid-bench-dask-"))
    config = {"epochs": args.epochs, "init": "file", "refine": False}

    def grid(name: str):
        return make_grid(
            args.models,
            args.data,
            args.regs,
            args.seeds,
            out / name,
            labels=model_labels(args.models),
            config=config,
        )

    pool_tasks, dask_tasks = grid("pool"), grid("dask")
    n = len(pool_tasks)
    print(
        f"{n} runs ({args.epochs} epochs) on {args.workers} workers; outputs in {out}", flush=True
    )

    progress = GridProgress(n)
    start = time.perf_counter()
    pool = run_grid(pool_tasks, jobs=args.workers, progress=progress)
    pool_s = time.perf_counter() - start
    progress.close()

    progress = GridProgress(n)
    start = time.perf_counter()
    with grid_executor(cluster=f"local:{args.workers}") as (executor, _):
        started_s = time.perf_counter() - start
        dask = run_grid(dask_tasks, executor=executor, progress=progress)
        grid_s = time.perf_counter() - start - started_s
    dask_s = time.perf_counter() - start
    progress.close()

    failed = [r for r in pool + dask if "error" in r]
    for record in failed:
        print(f"FAILED: {record['task']['out']}: {record['error']}")
    differ = [
        (a.out, b.out)
        for a, b in zip(pool_tasks, dask_tasks, strict=True)
        if "error" not in pool[pool_tasks.index(a)] and _metrics(a) != _metrics(b)
    ]
    print("\n| executor | wall (s) | runs | of which starting/stopping the cluster (s) |")
    print("| --- | --- | --- | --- |")
    print(f"| local pool, {args.workers} processes | {pool_s:.1f} | {n} | — |")
    print(
        f"| Dask LocalCluster, {args.workers} workers | {dask_s:.1f} | {n} "
        f"| {dask_s - grid_s:.1f} (start {started_s:.1f}) |"
    )
    print(f"\noverhead of Dask: {dask_s - pool_s:+.1f} s ({(dask_s / pool_s - 1) * 100:+.0f} %)")
    same = "identical" if not differ else f"DIFFERENT in {len(differ)} runs: {differ[:3]}"
    print(f"report metrics, pool vs Dask, run by run: {same}")
    return 1 if differ or failed else 0


if __name__ == "__main__":
    sys.exit(main())
