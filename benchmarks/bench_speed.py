"""Speed benchmark: the wall time of ``kinid identify`` at its defaults, stage by stage.

Cases (issue 14's table):

- ``demo``: the README's first command (``models/hand.urdf``, ``models/hand_demo.npz``, VAE);
- ``hand``: the real hand (``../shared/data/hand_testbench``: 3000 frames, 7 hinges), AE;
- ``finger``: the 4-joint finger, 5000 simulated frames (as ``bench_accuracy.py`` makes them:
  0.5 mm / 0.2° noise, tracker offsets, 2 % dropouts, a start 10° and 5 mm off);
- ``knee``: the 1-DOF knee, 5000 simulated frames, the same way.

Each run is ``kinid identify`` in a subprocess (what a user gets), one at a time, with kinid's
bytecode cached (as after a first run); its stage timings come from ``report.json``. With
``--load`` every case also runs next to a CPU-bound process (a busy Python loop), to check that
a run slows roughly in proportion to the load (``kinid.threads``). ``--threads`` sets
``KINID_THREADS`` for the runs.

    python benchmarks/bench_speed.py [--cases demo,hand,finger,knee] [--load] [--threads N]
        [--out speed.json] [-- extra identify options]
"""

from __future__ import annotations

import argparse
import compileall
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HAND = REPO.parent / "shared" / "data" / "hand_testbench"
STAGES = ("initial guess", "autoencoder", "refine", "gauge", "report")
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _inputs(case: str, work: Path) -> tuple[Path, Path, list[str]]:
    """(model, data, extra options) of a case; simulated cases are written into ``work``."""
    if case == "demo":
        return REPO / "models" / "hand.urdf", REPO / "models" / "hand_demo.npz", ["--reg", "vae"]
    if case == "hand":
        return HAND / "hand_init.xml", HAND / "poses.npz", []
    from bench_accuracy import CASES, NOISE, _simulate

    name = {"finger": "finger_4dof", "knee": "knee_1dof"}[case]
    data, start, *_ = _simulate(CASES[name], NOISE["0.5"], 5000, 0, work / case)
    return start, data, []


def _busy() -> None:
    while True:
        pass


def run_case(case: str, work: Path, extra: list[str], load: bool) -> dict:
    """One ``kinid identify`` run of ``case``: wall and CPU seconds, stage timings, metrics."""
    robot, data, options = _inputs(case, work)
    out = work / f"{case}-{'loaded' if load else 'alone'}"
    cmd = [sys.executable, "-m", "kinid", "identify", "--robot", str(robot), "--data", str(data)]
    cmd += ["--out", str(out), "--force", "-q", *options, *extra]
    hog = None
    if load:
        hog = multiprocessing.Process(target=_busy, daemon=True)
        hog.start()
    try:
        before = os.times()
        began = time.perf_counter()
        done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
        wall = time.perf_counter() - began
        after = os.times()
    finally:
        if hog is not None:
            hog.terminate()
            hog.join()
    if done.returncode != 0:
        return {"case": case, "load": load, "error": done.stderr.strip()[-500:]}
    report = json.loads((out / "report.json").read_text())
    refinement = report.get("refinement") or {}
    return {
        "case": case,
        "load": load,
        "wall_s": wall,
        "cpu_s": (after.children_user + after.children_system)
        - (before.children_user + before.children_system),
        "timing": report["timing"],
        "val_mse": report["metrics"]["val_mse"],
        "refine_iterations": refinement.get("iterations"),
        "threads": os.environ.get("KINID_THREADS", "default"),
    }


def table(rows: list[dict]) -> str:
    """The rows as a markdown table."""
    header = ["case", "load", "wall (s)", "CPU (s)", *STAGES, "LM iterations", "val_mse"]
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['case']} | {row['load']} | error: {row['error'][-80:]} |")
            continue
        timing = row["timing"]
        cells = [
            row["case"],
            "busy process" if row["load"] else "alone",
            f"{row['wall_s']:.1f}",
            f"{row['cpu_s']:.1f}",
            *(f"{timing.get(stage, 0.0):.1f}" for stage in STAGES),
            str(row["refine_iterations"]),
            f"{row['val_mse']:.3g}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="demo,hand,finger,knee")
    parser.add_argument("--load", action="store_true", help="also run next to a busy process")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("extra", nargs="*", help="options passed to kinid identify")
    args = parser.parse_args(argv)
    if args.threads is not None:
        os.environ["KINID_THREADS"] = str(args.threads)
    # as after a first run: kinid's bytecode is cached (PYTHONDONTWRITEBYTECODE would make every
    # run compile every module again, a few tenths of a second a run)
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    compileall.compile_dir(REPO / "kinid", quiet=1)
    compileall.compile_dir(REPO / "plugins", quiet=1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases.split(","):
            if case == "hand" and not HAND.exists():
                print(f"skipping hand: {HAND} not found", file=sys.stderr)
                continue
            for load in (False, True) if args.load else (False,):
                row = run_case(case, Path(tmp), args.extra, load)
                rows.append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
    print(table(rows))
    if args.out is not None:
        args.out.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
