"""Scale benchmark: memory and time of ``kinid identify`` on long recordings.

Simulates the 7-body hand (``models/hand.urdf``, every segment tracked) at 100 Hz for each frame
count, writes it as a float32 ``.npz`` (1,000,000 frames × 7 bodies ≈ 450 MB), and runs
``kinid identify`` on it in a subprocess with one warm-up epoch and one autoencoder epoch
(refinement on, on its default 5000 frames). Reported per frame count: the file size, the
child's peak resident memory (``getrusage``), the wall time of each stage and the time of one
epoch (the autoencoder stage), and the memory per frame, which must stay flat (linear growth).

    python benchmarks/bench_scale.py [--frames 100000,300000,1000000] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _simulate(frames: int, path: Path) -> float:
    """Write a float32 recording of ``frames`` frames; returns the seconds it took."""
    import kinid

    began = time.perf_counter()
    model = kinid.load_robot(REPO / "models" / "hand.urdf")
    pieces, times = [], []
    block = 200_000  # simulate in blocks: the generator's memory stays bounded too
    for start in range(0, frames, block):
        count = min(block, frames - start)
        recording, _, _ = kinid.simulate(model, count, seed=start, tracker_offsets=False)
        pieces.append({n: p.astype(np.float32) for n, p in recording.poses.items()})
        times.append(recording.time + start / 100.0)
    arrays = {name: np.concatenate([p[name] for p in pieces]) for name in pieces[0]}
    np.savez(path, time=np.concatenate(times), **arrays)
    return time.perf_counter() - began


def _run(data: Path, out: Path) -> dict:
    command = [
        sys.executable,
        "-m",
        "kinid",
        "identify",
        "--robot",
        str(REPO / "models" / "hand.urdf"),
        "--data",
        str(data),
        "--out",
        str(out),
        "--epochs",
        "1",
        "--warmup-epochs",
        "1",
        "--quiet",
    ]
    began = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    done = subprocess.run(command, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - began
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1:], "wall_s": wall}
    report = json.loads((out / "report.json").read_text())
    return {
        "wall_s": round(wall, 1),
        "peak_rss_mb": round(max(peak_kb, before) / 1024, 1),
        "timing_s": report["timing"],
        "epoch_s": report["timing"].get("autoencoder"),
        "val_mse": report["metrics"].get("val_mse"),
        "refinement": {k: report["refinement"][k] for k in ("iterations", "converged", "frames")},
    }


def main() -> None:
    """Run the benchmark and print a markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", default="100000,300000,1000000")
    parser.add_argument("--out", type=Path, default=Path("bench_scale_results.json"))
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for frames in (int(f) for f in args.frames.split(",")):
            data = Path(tmp) / f"hand_{frames}.npz"
            simulate_s = _simulate(frames, data)
            result = _run(data, Path(tmp) / f"run_{frames}")
            result.update(frames=frames, file_mb=round(data.stat().st_size / 2**20, 1))
            result["simulate_s"] = round(simulate_s, 1)
            rows.append(result)
            print(json.dumps(result), file=sys.stderr, flush=True)
            data.unlink()
    args.out.write_text(json.dumps({"threads": os.environ.get("OMP_NUM_THREADS"), "rows": rows}))
    print("| frames | file MB | peak RSS MB | RSS per frame (kB) | epoch s | refine s | total s |")
    print("|---|---|---|---|---|---|---|")
    for row in rows:
        if "error" in row:
            print(f"| {row['frames']} | {row['file_mb']} | error: {row['error']} |")
            continue
        timing = row["timing_s"]
        per_frame = row["peak_rss_mb"] * 1024 / row["frames"]
        print(
            f"| {row['frames']:,} | {row['file_mb']} | {row['peak_rss_mb']:.0f} | "
            f"{per_frame:.2f} | {row['epoch_s']:.1f} | {timing.get('refine', 0):.1f} | "
            f"{timing['total']:.1f} |"
        )


if __name__ == "__main__":
    main()
