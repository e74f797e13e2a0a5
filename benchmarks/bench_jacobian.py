"""Benchmark: the refinement's Jacobians, forward-mode AD through the chain vs. along the tree.

Times :func:`kinid.identify.refinement.geometry_jacobian.autodiff_jacobians` (what the refinement's
``normal_equations`` does: :func:`kinid.identify.refinement.ik.forward_jacobian` for ``jq`` and
``jt``, one
tangent per column through the whole chain) against
:func:`kinid.identify.refinement.geometry_jacobian.residual_jacobians` (local derivatives
propagated along
the tree) on the weighted pose residual of a chunk of frames, learning the axes, positions and
tracker offsets, in float64. Cases:

* ``real``: the real hand (``../shared/data/hand_testbench/hand_init.xml`` + ``poses.npz``, 7
  hinges, 7 tracked bodies, p = 84), a 445-frame chunk; ``real-all``: all 2700 training frames
  in one call; ``real-chunks``: all 2700 in chunks of 445, as the refinement goes through them
  (forward-mode AD one chunk at a time against
  :func:`~kinid.identify.refinement.geometry_jacobian.residual_jacobian_chunks`);
* ``demo``: the bundled ``models/hand.urdf`` + ``models/hand_demo.npz``, a 445-frame chunk.

Each cell runs both once (they are checked to agree), then the two alternately ``--repeats``
times; the medians are reported. The coordinates are random (the cost does not depend on them)
and the weights random.

On a machine whose cores are busy with other work, two torch threads can be several times
slower than one for both (OpenMP's threads spin-wait for a core at every parallel operation);
``OMP_WAIT_POLICY=PASSIVE`` in the environment avoids that.

Usage::

    python benchmarks/bench_jacobian.py                 # threads 2 and 1, every case
    python benchmarks/bench_jacobian.py --threads 1 --repeats 3 --json out.json
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

import kinid
from kinid.identify.chain import TrackedChain
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.refinement.geometry_jacobian import (
    autodiff_jacobians,
    residual_jacobian_chunks,
    residual_jacobians,
)

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "hand_testbench"
GROUPS = ["axes", "positions", "tracker_offsets"]


def _setup(model_path: Path, poses_path: Path, frames: int | None, seed: int = 0):
    recording = kinid.read_recording(poses_path)
    model = kinid.load_robot(model_path)
    bodies = [b for b in recording.poses if b in model.frame_names]
    chain = TrackedChain(model, bodies)
    dataset = PoseDataset(recording, chain)
    chosen = dataset.train_frames if frames is None else dataset.train_frames[:frames]
    batch = dataset.batch(chosen)
    params = chain.geometry_parameters(GROUPS)
    theta = torch.cat([p.detach().reshape(-1) for p in params])
    generator = torch.Generator().manual_seed(seed)
    q = 0.3 * torch.randn(len(batch), model.n_dof, generator=generator, dtype=theta.dtype)
    sqrt_w = torch.rand(len(batch), len(bodies), 1, generator=generator, dtype=theta.dtype)
    return chain, params, theta, q, batch, sqrt_w


def _time(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def _chunked(chunk: int):
    """``(forward-mode AD, tree)`` over all the frames, ``chunk`` at a time (lists of chunks)."""

    def pieces(q):
        return [slice(i, min(i + chunk, q.shape[0])) for i in range(0, q.shape[0], chunk)]

    def ad(chain, params, theta, q, batch, sqrt_w):
        return [
            autodiff_jacobians(chain, params, theta, q[s], batch[s], sqrt_w[s]) for s in pieces(q)
        ]

    def tree(chain, params, theta, q, batch, sqrt_w):
        return list(residual_jacobian_chunks(chain, params, theta, q, batch, pieces(q), sqrt_w))

    return ad, tree


def _joined(out) -> tuple:
    """One ``(residual, jt, jq)`` from a list of chunks (or one already)."""
    if isinstance(out, list):
        return tuple(torch.cat(parts) for parts in zip(*out, strict=True))
    return out


def _cell(name: str, setup, threads: int, repeats: int, chunk: int | None) -> dict:
    torch.set_num_threads(threads)
    chain, params, theta, q, batch, sqrt_w = setup
    args = (chain, params, theta, q, batch, sqrt_w)
    slow, fast = (autodiff_jacobians, residual_jacobians) if chunk is None else _chunked(chunk)
    reference, mine = _joined(slow(*args)), _joined(fast(*args))
    error = max(
        float((a - b).abs().max() / b.abs().max().clamp(min=1e-300))
        for a, b in zip(mine, reference, strict=True)
    )
    del reference, mine
    ad, tree = [], []
    for _ in range(repeats):
        ad += _time(lambda: slow(*args), 1)
        tree += _time(lambda: fast(*args), 1)
    row = {
        "case": name,
        "frames": int(q.shape[0]),
        "chunk": chunk,
        "p": int(theta.numel()),
        "n_dof": int(q.shape[1]),
        "threads": threads,
        "forward_jacobian_s": statistics.median(ad),
        "tree_s": statistics.median(tree),
        "speedup": statistics.median(ad) / statistics.median(tree),
        "max_rel_diff": error,
    }
    print(
        f"{name:>11} frames={row['frames']:5d} p={row['p']:3d} threads={threads}: "
        f"forward_jacobian {row['forward_jacobian_s'] * 1e3:8.1f} ms, tree "
        f"{row['tree_s'] * 1e3:7.1f} ms, {row['speedup']:5.1f}x (max rel diff {error:.1e})",
        flush=True,
    )
    return row


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print one line per cell and optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[2, 1])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    cases = []
    real = (REAL / "hand_init.xml", REAL / "poses.npz")
    if (REAL / "poses.npz").exists():
        cases.append(("real", *real, 445, None))
        cases.append(("real-all", *real, None, None))
        cases.append(("real-chunks", *real, None, 445))
    else:
        print(f"no {REAL}: the real hand is skipped", file=sys.stderr)
    demo = (ROOT / "models" / "hand.urdf", ROOT / "models" / "hand_demo.npz")
    cases.append(("demo", *demo, 445, None))
    rows = []
    for name, model_path, poses_path, frames, chunk in cases:
        setup = _setup(model_path, poses_path, frames)
        for threads in args.threads:
            repeats = args.repeats if frames is not None else max(1, (args.repeats + 1) // 2)
            rows.append(_cell(name, setup, threads, repeats, chunk))
    if args.json is not None:
        meta = {"torch": torch.__version__, "numpy": np.__version__, "machine": platform.node()}
        args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
