"""Growth benchmark: how the cost of ``kinid identify`` grows with the work, in R and memory.

Three sweeps, each ``kinid identify`` (or ``kinid compare``) in a subprocess at its defaults,
one at a time, with the child's peak resident memory (``getrusage``) and wall time:

- ``frames``: the hand (``models/hand.urdf``, every segment tracked, 0.5 mm / 0.2° noise,
  tracker offsets) simulated with ``--frames`` frames each (default 1000, 10000, 100000);
- ``joints``: a serial chain of N hinges (axes cycling x, y, z; 0.1 m segments; every segment
  tracked), 300 frames, N in ``--joints`` (default 15, 30, 60);
- ``grid``: ``kinid compare`` of the 1-DOF knee (5000 frames each), AE only, one seed,
  ``--epochs 50`` (compare's default is the paper's 300, without refinement), on 1, 2 and 4
  recordings (``--recordings``), ``--jobs 1``.

Each sweep's growth exponent is the least-squares slope of log(wall) (and log(peak memory)) on
log(size). Times are also given in R: seconds over ``reference_s`` of
``../shared/bench/machine_speed.py``, run first (or ``--reference-s``).

    python benchmarks/bench_growth.py [--sweeps frames,joints,grid] [--frames 1000,10000,100000]
        [--joints 15,30,60] [--recordings 1,2,4] [--reference-s S] [--out growth.json]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_speed import reference_seconds  # noqa: E402

AXES = ("1 0 0", "0 1 0", "0 0 1")


def chain_urdf(joints: int) -> str:
    """A serial chain of ``joints`` hinges, 0.1 m apart, axes cycling x, y, z."""
    links = ['  <link name="base"/>']
    parts = []
    for i in range(joints):
        parent = "base" if i == 0 else f"link{i - 1}"
        links.append(f'  <link name="link{i}"/>')
        parts.append(
            f'  <joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i}"/><origin xyz="0 0 0.1"/><axis xyz="{AXES[i % 3]}"/>'
            '<limit lower="-0.8" upper="0.8" effort="1" velocity="1"/></joint>'
        )
    body = "\n".join(links + parts)
    return f'<?xml version="1.0"?>\n<robot name="chain{joints}">\n{body}\n</robot>\n'


def _child(cmd: list[str]) -> dict:
    """Run ``cmd``; its wall seconds and peak RSS (MB), or its error."""
    script = (
        "import resource, subprocess, sys, time\n"
        "t = time.perf_counter()\n"
        "done = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
        "wall = time.perf_counter() - t\n"
        "peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024\n"
        "print(done.returncode, wall, peak)\n"
        "sys.stderr.write(done.stderr[-2000:])\n"
    )
    done = subprocess.run([sys.executable, "-c", script, *cmd], capture_output=True, text=True)
    code, wall, peak = done.stdout.split()
    if code != "0":
        return {"error": done.stderr.strip()[-400:]}
    return {"wall_s": float(wall), "peak_mb": float(peak)}


def _simulate(robot: Path, frames: int, out: Path, seed: int = 0) -> Path:
    cmd = [sys.executable, "-m", "kinid", "simulate", "--robot", str(robot), "--out", str(out)]
    cmd += ["--frames", str(frames), "--seed", str(seed), "--tracker-offsets", "--force"]
    cmd += ["--perturb-deg", "5", "--perturb-mm", "3"]
    subprocess.run(cmd, check=True, capture_output=True)
    return out


def _start(sim: Path) -> Path:
    return next(p for p in (sim / "start.urdf", sim / "start.xml") if p.exists())


def _identify(robot: Path, data: Path, out: Path) -> dict:
    cmd = [sys.executable, "-m", "kinid", "identify", "--robot", str(robot), "--data", str(data)]
    return _child([*cmd, "--out", str(out), "--force", "-q"])


def sweep_frames(sizes: list[int], work: Path) -> list[dict]:
    rows = []
    for frames in sizes:
        sim = _simulate(REPO / "models" / "hand.urdf", frames, work / f"hand{frames}")
        row = _identify(_start(sim), sim / "data.npz", work / f"hand{frames}-run")
        rows.append({"size": frames, **row})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def sweep_joints(sizes: list[int], work: Path) -> list[dict]:
    rows = []
    for joints in sizes:
        robot = work / f"chain{joints}.urdf"
        robot.write_text(chain_urdf(joints))
        sim = _simulate(robot, 300, work / f"chain{joints}")
        row = _identify(_start(sim), sim / "data.npz", work / f"chain{joints}-run")
        rows.append({"size": joints, **row})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def sweep_grid(sizes: list[int], work: Path) -> list[dict]:
    knee = REPO / "models" / "knee_1dof.urdf"
    sims = [_simulate(knee, 5000, work / f"knee{seed}", seed) for seed in range(max(sizes))]
    rows = []
    for count in sizes:
        cmd = [sys.executable, "-m", "kinid", "compare", "--robot", str(_start(sims[0]))]
        for sim in sims[:count]:
            cmd += ["--data", str(sim / "data.npz")]
        cmd += ["--reg", "ae", "--seeds", "1", "--jobs", "1", "--epochs", "50"]
        cmd += ["--out", str(work / f"grid{count}")]
        row = _child([*cmd, "--force"])
        rows.append({"size": count, **row})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def exponent(rows: list[dict], key: str) -> float | None:
    """Least-squares slope of log(``key``) on log(size) over the rows that ran."""
    good = [r for r in rows if key in r]
    if len(good) < 2:
        return None
    x = np.log([r["size"] for r in good])
    y = np.log([r[key] for r in good])
    return float(np.polyfit(x, y, 1)[0])


SWEEPS = {"frames": sweep_frames, "joints": sweep_joints, "grid": sweep_grid}
UNITS = {"frames": "frames", "joints": "hinges", "grid": "recordings"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweeps", default="frames,joints,grid")
    parser.add_argument("--frames", default="1000,10000,100000")
    parser.add_argument("--joints", default="15,30,60")
    parser.add_argument("--recordings", default="1,2,4")
    parser.add_argument("--reference-s", type=float, default=None)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    reference_s = args.reference_s or reference_seconds()
    print(f"reference_s={reference_s:.3f}", file=sys.stderr, flush=True)
    sizes = {
        "frames": [int(v) for v in args.frames.split(",")],
        "joints": [int(v) for v in args.joints.split(",")],
        "grid": [int(v) for v in args.recordings.split(",")],
    }
    results: dict = {"reference_s": reference_s}
    lines = [f"reference_s = {reference_s:.3f} s", ""]
    lines += ["| sweep | size | wall s | wall R | peak MB |", "| --- | --- | --- | --- | --- |"]
    began = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.sweeps.split(","):
            rows = SWEEPS[name](sizes[name], Path(tmp))
            results[name] = {
                "rows": rows,
                "time_exponent": exponent(rows, "wall_s"),
                "memory_exponent": exponent(rows, "peak_mb"),
            }
            for row in rows:
                if "error" in row:
                    lines.append(f"| {name} | {row['size']} | error: {row['error'][-60:]} | | |")
                    continue
                wall = row["wall_s"]
                lines.append(
                    f"| {name} | {row['size']} {UNITS[name]} | {wall:.1f} | "
                    f"{wall / reference_s:.2f} | {row['peak_mb']:.0f} |"
                )
    lines.append("")
    for name in args.sweeps.split(","):
        t, m = results[name]["time_exponent"], results[name]["memory_exponent"]
        fmt = lambda v: "n/a" if v is None or math.isnan(v) else f"{v:.2f}"  # noqa: E731
        lines.append(f"- {name}: time ∝ size^{fmt(t)}, peak memory ∝ size^{fmt(m)}")
    lines.append(f"\n({time.perf_counter() - began:.0f} s in all)")
    print("\n".join(lines))
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
