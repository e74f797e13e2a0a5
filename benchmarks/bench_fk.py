"""Benchmark: FK + backward into the learnable geometry, kinid vs pytorch-kinematics.

Both libraries evaluate the same 7-DOF arm (``models/arm_7dof.urdf``) in the same process. The timed
step is one forward pass to the flange pose, ``loss = pose.sum()`` and ``loss.backward()`` with
gradients reaching the geometry:

* kinid: every parameter of ``kinid.load_robot(...)`` (joint axes and positions, fixed link
  transforms) requires grad.
* pytorch-kinematics: the chain's joint axes (``chain.axes``) and its static link offsets
  (``chain._static_offsets``, the fixed 4x4 transforms) are made leaf tensors requiring grad, and
  FK runs with ``analytical_grad=False`` (its default analytical backward returns gradients for the
  joint angles only and none for the geometry).

Both gradients are checked to be non-zero, and the flange poses of both are checked to agree to
1e-9 in float64 before timing. Each cell is the median of N repeats after a warm-up, the two
libraries timed in alternation, with N chosen so that a cell takes about ``--seconds`` seconds.

Usage::

    python benchmarks/bench_fk.py             # batches 1k, 10k, 100k; float32 and float64
    python benchmarks/bench_fk.py --quick     # batches 1k, 10k; shorter cells
    python benchmarks/bench_fk.py --json out.json --threads 2
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

import kinid

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "arm_7dof.urdf"
FLANGE = "flange"


def _kinid_step(model: kinid.KinematicModel, q: torch.Tensor) -> Callable[[], torch.Tensor]:
    params = list(model.parameters())

    def step() -> torch.Tensor:
        for p in params:
            p.grad = None
        pose = model.forward(q, frames=[FLANGE])[FLANGE]  # (m, 4, 4)
        loss = pose.sum()
        loss.backward()
        return loss

    return step


def _pk_chain(dtype: torch.dtype):
    import pytorch_kinematics as pk

    chain = pk.build_serial_chain_from_urdf(MODEL.read_text(), FLANGE).to(dtype=torch.float64)
    # pytorch-kinematics parses ``rpy`` in float32; take the exact float64 joint origins and axes
    # of the same file (yourdfpy) so that the float64 comparison is meaningful.
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(MODEL), load_meshes=False)
    by_child = {joint.child: joint for joint in urdf.robot.joints}
    offsets = chain._static_offsets.detach().clone()
    for name, index in chain.frame_to_idx.items():
        if name in by_child and by_child[name].origin is not None:
            offsets[index] = torch.as_tensor(by_child[name].origin, dtype=torch.float64)
    axes = chain.axes.detach().clone()
    for i, name in enumerate(chain.get_joint_parameter_names()):
        axis = torch.as_tensor(urdf.joint_map[name].axis, dtype=torch.float64)
        axes[i] = axis / axis.norm()
    chain = chain.to(dtype=dtype)
    chain.axes = axes.to(dtype).requires_grad_(True)  # (n_joints, 3)
    chain._static_offsets = offsets.to(dtype).requires_grad_(True)  # (F, 4, 4)
    return chain


def _pk_step(chain, q: torch.Tensor) -> Callable[[], torch.Tensor]:
    index = chain.frame_to_idx[FLANGE]

    def step() -> torch.Tensor:
        chain.axes.grad = None
        chain._static_offsets.grad = None
        poses = chain.forward_kinematics_tensor(q, analytical_grad=False)  # (F, m, 4, 4)
        loss = poses[index].sum()
        loss.backward()
        return loss

    return step


def _kinid_model(dtype: torch.dtype) -> kinid.KinematicModel:
    return kinid.load_robot(MODEL).to(dtype)


def _random_q(
    model: kinid.KinematicModel, batch: int, dtype: torch.dtype, seed: int = 0
) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    limits = model.joint_ranges()
    limits = torch.where(torch.isfinite(limits), limits, torch.sign(limits) * torch.pi)
    u = torch.rand(batch, model.n_dof, generator=gen, dtype=torch.float64)
    return (limits[:, 0] + u * (limits[:, 1] - limits[:, 0])).to(dtype)


def check_agreement() -> float:
    """Flange poses of kinid and pytorch-kinematics agree in float64 and both have geometry grads.

    Returns:
        The largest absolute difference of the flange poses over 1000 random configurations.
    """
    model = _kinid_model(torch.float64)
    chain = _pk_chain(torch.float64)
    if chain.get_joint_parameter_names() != model.joint_names:
        raise SystemExit(
            f"joint order differs: {chain.get_joint_parameter_names()} vs {model.joint_names}"
        )
    q = _random_q(model, 1000, torch.float64, seed=1)
    ours = model.forward(q, frames=[FLANGE])[FLANGE]
    theirs = chain.forward_kinematics_tensor(q, analytical_grad=False)[chain.frame_to_idx[FLANGE]]
    error = float((ours - theirs).detach().abs().max())
    if error > 1e-9:
        raise SystemExit(f"flange poses differ by {error:.3g} (> 1e-9)")
    _kinid_step(model, q)()
    grads = [p.grad for p in model.parameters()]
    if any(g is None for g in grads) or sum(float(g.abs().sum()) for g in grads) == 0.0:
        raise SystemExit("kinid: no gradient reached the geometry")
    _pk_step(chain, q)()
    for name, tensor in (("axes", chain.axes), ("static offsets", chain._static_offsets)):
        if tensor.grad is None or float(tensor.grad.abs().sum()) == 0.0:
            raise SystemExit(f"pytorch-kinematics: no gradient reached the {name}")
    return error


def time_steps(
    steps: list[Callable[[], torch.Tensor]], seconds: float, warmup: int = 3
) -> list[float]:
    """Median wall time of each step in milliseconds, repeated to fill about ``seconds`` in all.

    The steps are timed in alternation (a, b, a, b, ...), so that load from other processes on the
    machine affects them alike.
    """
    for step in steps:
        for _ in range(warmup):
            step()
    first = 0.0
    for step in steps:
        start = time.perf_counter()
        step()
        first += time.perf_counter() - start
    repeats = int(min(200, max(5, seconds / max(first, 1e-6))))
    times: list[list[float]] = [[] for _ in steps]
    for _ in range(repeats):
        for step, out in zip(steps, times, strict=True):
            start = time.perf_counter()
            step()
            out.append(time.perf_counter() - start)
    return [1e3 * statistics.median(out) for out in times]


def run(batches: list[int], dtypes: list[torch.dtype], seconds: float) -> list[dict]:
    """Time every (batch, dtype) cell for both libraries; returns one row per cell."""
    rows = []
    for dtype in dtypes:
        model = _kinid_model(dtype)
        chain = _pk_chain(dtype)
        for batch in batches:
            q = _random_q(model, batch, dtype)
            ours, theirs = time_steps([_kinid_step(model, q), _pk_step(chain, q)], seconds)
            row = {
                "batch": batch,
                "dtype": str(dtype).replace("torch.", ""),
                "kinid_ms": ours,
                "pk_ms": theirs,
                "speedup": theirs / ours,
            }
            rows.append(row)
            print(
                f"{batch:>8d}  {row['dtype']:>8s}  {ours:10.2f}  {theirs:10.2f}  "
                f"{row['speedup']:7.2f}x",
                flush=True,
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="batches 1k and 10k, short cells")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument("--seconds", type=float, default=None, help="target seconds per cell")
    parser.add_argument("--json", type=Path, default=None, help="also write the table as JSON")
    args = parser.parse_args(argv)

    from importlib.metadata import version

    import pytorch_kinematics as pk  # noqa: F401  (fail early when it is missing)

    torch.set_num_threads(args.threads)
    batches = [1_000, 10_000] if args.quick else [1_000, 10_000, 100_000]
    seconds = args.seconds if args.seconds is not None else (0.5 if args.quick else 2.0)
    error = check_agreement()
    print(
        f"FK + backward to the flange of {MODEL.name}, {args.threads} threads, "
        f"torch {torch.__version__}, pytorch-kinematics {version('pytorch-kinematics')}; "
        f"float64 flange poses agree to {error:.1e}"
    )
    print(f"{'batch':>8s}  {'dtype':>8s}  {'kinid ms':>10s}  {'pk ms':>10s}  {'speedup':>8s}")
    rows = run(batches, [torch.float32, torch.float64], seconds)
    if args.json is not None:
        meta = {
            "model": MODEL.name,
            "threads": args.threads,
            "torch": torch.__version__,
            "pytorch_kinematics": version("pytorch-kinematics"),
            "kinid": kinid.__version__,
            "python": sys.version.split()[0],
            "machine": platform.machine(),
            "max_pose_difference_float64": error,
        }
        args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
