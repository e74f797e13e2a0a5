"""What bounds each stage of ``identify``: its arithmetic and its op count against its time.

For each stage of a run at the defaults (the README's demo, or the real hand), three numbers:

- **measured**: the stage's wall time in an uninstrumented run (``run.timing``);
- **arithmetic floor**: the floating-point operations of its torch matrix products (counted per
  op with ``torch.utils.flop_counter``'s formulas: ``mm``, ``addmm``, ``bmm``...; elementwise
  work is not counted, so this is a floor) divided by the machine's dense rate for their
  dtype (float32 or float64), measured here on one thread with 1024 × 256 by 256 × 256
  products;
- **dispatch floor**: the number of torch ops the stage runs (forward and backward, counted
  with a ``TorchDispatchMode``) times the machine's cost of one minimal op (a 3-vector add),
  measured here: the time the stage would take if every op did no work at all;


The ratios say what bounds a stage: near the dispatch floor, the count of small ops (per-op
overhead: fewer, larger ops would help, not faster arithmetic); near the arithmetic floor, the
arithmetic; far above both, Python and numpy work between the ops (the rest). Everything is in
seconds and in R (``../shared/bench/machine_speed.py``'s ``reference_s``, measured first unless
``--reference-s`` is given). The counted run is a second run of the same case (same seed, so
the same work); the counting mode slows it but does not change what it computes.

    python benchmarks/bench_stage_bounds.py [--case demo|hand] [--reference-s S] [--json F]
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import flop_registry

import kinid
from kinid.identify.config import IdentifyConfig

REPO = Path(__file__).resolve().parents[1]
HAND = REPO.parent / "shared" / "data" / "hand_testbench"
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_speed import reference_seconds  # noqa: E402

CASES = {
    "demo": (REPO / "models" / "hand.urdf", REPO / "models" / "hand_demo.npz", {"reg": "vae"}),
    "hand": (HAND / "hand_init.xml", HAND / "poses.npz", {}),
}
"""Case → (model, recording, identify options): the README's demo and the real hand."""


class _Counting(TorchDispatchMode):
    """Counts the torch ops run inside it and the FLOPs of those with a formula."""

    def __init__(self) -> None:
        super().__init__()
        self.ops = 0
        self.flops: dict[torch.dtype, int] = {}

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        self.ops += 1
        formula = flop_registry.get(func._overloadpacket)
        if formula is not None:
            dtype = out.dtype if isinstance(out, torch.Tensor) else torch.float64
            count = int(formula(*args, **kwargs, out_val=out))
            self.flops[dtype] = self.flops.get(dtype, 0) + count
        return out


class _CountedStage:
    """A stage run inside a :class:`_Counting` mode (its name and options are the stage's)."""

    def __init__(self, stage, counts: dict) -> None:
        self._stage = stage
        self.name = stage.name
        self.rerun_on_resume = getattr(stage, "rerun_on_resume", False)
        self._counts = counts

    def run(self, run) -> None:
        with _Counting() as mode:
            self._stage.run(run)
        self._counts[self.name] = (mode.ops, mode.flops)


def _best(work, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        began = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - began)
    return best


def machine_rates(dtype: torch.dtype) -> dict[str, float]:
    """One thread's cost of a minimal op (s) and dense matrix-product rate (FLOP/s)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        a, b = torch.ones(3, dtype=dtype), torch.ones(3, dtype=dtype)
        n = 20_000

        def adds() -> None:
            for _ in range(n):
                torch.add(a, b)

        op_s = _best(adds) / n
        x = torch.randn(1024, 256, dtype=dtype)
        w = torch.randn(256, 256, dtype=dtype)
        k = 50

        def products() -> None:
            for _ in range(k):
                x @ w

        flop_rate = k * 2 * 1024 * 256 * 256 / _best(products)
    finally:
        torch.set_num_threads(threads)
    return {"op_s": op_s, "flop_rate": flop_rate}


def stage_bounds(case: str) -> dict:
    """Measured time, op count, FLOPs and floors of each stage of ``case``."""
    from kinid.identify.run import DEFAULT_STAGES

    identify = importlib.import_module("kinid.identify.run").identify
    model_path, data_path, options = CASES[case]
    recording = kinid.read_recording(data_path)
    config = IdentifyConfig.from_options(options)
    timed = identify(kinid.load_robot(model_path), recording, config)
    counts: dict[str, tuple[int, dict]] = {}
    stages = [_CountedStage(stage, counts) for stage in DEFAULT_STAGES]
    counted = identify(kinid.load_robot(model_path), recording, config, stages=stages)
    same = timed.report["metrics"] == counted.report["metrics"]
    rates = {dtype: machine_rates(dtype) for dtype in (torch.float32, torch.float64)}
    op_s = rates[torch.float64]["op_s"]
    rows = {}
    for name, (ops, flops) in counts.items():
        seconds = timed.timing.get(name, 0.0)
        rows[name] = {
            "measured_s": seconds,
            "ops": ops,
            "flops": sum(flops.values()),
            "flops_float32": flops.get(torch.float32, 0),
            "arithmetic_floor_s": sum(
                n / rates.get(d, rates[torch.float32])["flop_rate"] for d, n in flops.items()
            ),
            "dispatch_floor_s": ops * op_s,
        }
    named = {str(d).removeprefix("torch."): r for d, r in rates.items()}
    return {"case": case, "rates": named, "stages": rows, "same_result": same}


def table(result: dict, reference_s: float) -> str:
    """The markdown table of :func:`stage_bounds`, in seconds and R."""
    rates = result["rates"]
    out = [
        f"{result['case']}: reference_s = {reference_s:.3f} s; one op "
        f"{1e6 * rates['float64']['op_s']:.2f} µs; dense products (one thread) "
        f"{rates['float32']['flop_rate'] / 1e9:.1f} GFLOP/s float32, "
        f"{rates['float64']['flop_rate'] / 1e9:.1f} float64",
        "",
        "| stage | measured (R) | torch ops | GFLOP (float32 share) | arithmetic floor (R) "
        "| dispatch floor (R) |",
        "|---|---|---|---|---|---|",
    ]
    for name, row in result["stages"].items():
        measured = row["measured_s"]
        out.append(
            f"| {name} | {measured / reference_s:.3f} | {row['ops']:,} | {row['flops'] / 1e9:.2f} "
            f"({row['flops_float32'] / max(row['flops'], 1):.0%}) "
            f"| {row['arithmetic_floor_s'] / reference_s:.4f} "
            f"| {row['dispatch_floor_s'] / reference_s:.3f} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Measure ``reference_s``, then the case's stages; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), default="demo")
    parser.add_argument("--reference-s", type=float)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    reference_s = args.reference_s or reference_seconds()
    result = stage_bounds(args.case)
    result["reference_s"] = reference_s
    print(table(result, reference_s))
    if not result["same_result"]:
        print("warning: the counted run's metrics differ from the timed run's", file=sys.stderr)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
