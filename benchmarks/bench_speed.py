"""Speed benchmark: the wall time of ``kinid identify`` at its defaults, stage by stage, in R.

Every figure is also given in reference units (R): seconds divided by ``reference_s`` of
``../shared/bench/machine_speed.py``, run first in the same session (absolute seconds do not
carry from one machine to the next). Each case is run ``--repeats`` times (default 3) and its
median is reported.

Cases (issue 27's table):

- ``demo``: the README's first command (``models/hand.urdf``, ``models/hand_demo.npz``, VAE);
- ``hand``: the real hand (``../shared/data/hand_testbench``: 3000 frames, 7 hinges), AE;
- ``finger``: the 4-joint finger, 5000 simulated frames (as ``bench_accuracy.py`` makes them:
  0.5 mm / 0.2° noise, tracker offsets, 2 % dropouts, a start 10° and 5 mm off);
- ``knee``: the 1-DOF knee, 5000 simulated frames, the same way;
- ``knee3``: the 3-hinge knee (``models/knee_3dof.xml``, femur and tibia tracked), 5000
  simulated frames of each of ``--recordings`` recordings (seeds 0, 1, ...), explore on (the
  default); the median over the recordings, one run each;
- ``first``: the demo as a user's first run after ``pip install`` (kinid's bytecode removed,
  matplotlib's font cache in a new empty folder), beside the warm ``demo``;
- ``light``: the commands that need no tensors (``--version``, ``--help``, ``plugins``,
  ``data models/hand_demo.npz``, ``show models/hand.urdf``), the median of ``--repeats`` runs each.

Each run is ``kinid identify`` in a subprocess (what a user gets), one at a time, with kinid's
bytecode cached (as after a first run); its stage timings come from ``report.json``. With
``--load`` every case also runs next to a CPU-bound process (a busy Python loop), to check that
a run slows roughly in proportion to the load (``kinid.threads``). ``--threads`` sets
``KINID_THREADS`` for the runs.

    python benchmarks/bench_speed.py [--cases demo,first,hand,finger,knee,knee3,light] [--repeats 3]
        [--recordings 10] [--load] [--threads N] [--reference-s S] [--out speed.json]
        [-- extra identify options]
"""

from __future__ import annotations

import argparse
import compileall
import json
import multiprocessing
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HAND = REPO.parent / "shared" / "data" / "hand_testbench"
MACHINE_SPEED = REPO.parent / "shared" / "bench" / "machine_speed.py"
STAGES = ("initial guess", "autoencoder", "refine", "explore", "gauge", "report")
LIGHT = {
    "--version": ["--version"],
    "--help": ["--help"],
    "plugins": ["plugins"],
    "data": ["data", str(REPO / "models" / "hand_demo.npz")],
    "show": ["show", str(REPO / "models" / "hand.urdf")],
}
sys.path.insert(0, str(Path(__file__).resolve().parent))


def reference_seconds() -> float:
    """``reference_s`` of ``machine_speed.py``, run now (about 20 s)."""
    done = subprocess.run(
        [sys.executable, str(MACHINE_SPEED)], capture_output=True, text=True, check=True
    )
    found = re.search(r"reference_s=([0-9.]+)", done.stdout)
    if found is None:
        raise SystemExit(f"machine_speed.py printed no reference_s: {done.stdout!r}")
    return float(found.group(1))


def _inputs(case: str, work: Path, seed: int = 0) -> tuple[Path, Path, list[str]]:
    """(model, data, extra options) of a case; simulated cases are written into ``work``."""
    if case == "demo":
        return REPO / "models" / "hand.urdf", REPO / "models" / "hand_demo.npz", ["--reg", "vae"]
    if case == "hand":
        return HAND / "hand_init.xml", HAND / "poses.npz", []
    from bench_accuracy import CASES, NOISE, _simulate

    name = {"finger": "finger_4dof", "knee": "knee_1dof", "knee3": "knee_3dof"}[case]
    data, start, *_ = _simulate(CASES[name], NOISE["0.5"], 5000, seed, work / f"{case}-{seed}")
    return start, data, []


def _busy() -> None:
    while True:
        pass


def _as_first_run(work: Path) -> dict[str, str]:
    """Make the next run a first one: no bytecode of kinid, a matplotlib with no font cache.

    What a user's first ``kinid identify`` after ``pip install`` meets: pip byte-compiles the
    wheels it installs (torch, numpy, matplotlib...) but not an editable kinid, and matplotlib
    builds its font cache on its first import. Returns the environment of that run.
    """
    for folder in ("kinid", "plugins"):
        for cache in (REPO / folder).rglob("__pycache__"):
            shutil.rmtree(cache, ignore_errors=True)
    config = Path(tempfile.mkdtemp(prefix="mplconfig-", dir=work))
    return {**os.environ, "MPLCONFIGDIR": str(config)}


def run_case(
    case: str, work: Path, extra: list[str], load: bool, seed: int = 0, first: bool = False
) -> dict:
    """One ``kinid identify`` run of ``case``: wall and CPU seconds, stage timings, metrics.

    With ``first``, the run is a first run (:func:`_as_first_run`).
    """
    robot, data, options = _inputs(case, work, seed)
    out = work / f"{case}-{seed}-{'loaded' if load else 'alone'}"
    cmd = [sys.executable, "-m", "kinid", "identify", "--robot", str(robot), "--data", str(data)]
    cmd += ["--out", str(out), "--force", "-q", *options, *extra]
    env = _as_first_run(work) if first else None
    hog = None
    if load:
        hog = multiprocessing.Process(target=_busy, daemon=True)
        hog.start()
    try:
        before = os.times()
        began = time.perf_counter()
        done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=env)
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


def run_light(name: str) -> dict:
    """One run of a light command: its wall seconds and whether it succeeded."""
    cmd = [sys.executable, "-m", "kinid", *LIGHT[name]]
    began = time.perf_counter()
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - began
    if done.returncode != 0:
        return {"case": f"kinid {name}", "error": done.stderr.strip()[-500:]}
    return {"case": f"kinid {name}", "wall_s": wall}


def summary(case: str, runs: list[dict], reference_s: float) -> dict:
    """The median of a case's runs, in seconds and in R (``reference_s`` units)."""
    good = [r for r in runs if "error" not in r]
    if not good:
        return {"case": case, "error": runs[-1]["error"], "runs": runs}
    walls = [r["wall_s"] for r in good]
    row = {
        "case": case,
        "load": good[0].get("load", False),
        "runs": len(good),
        "wall_s": statistics.median(walls),
        "wall_range_s": [min(walls), max(walls)],
        "wall_r": statistics.median(walls) / reference_s,
    }
    if "timing" in good[0]:
        row["cpu_s"] = statistics.median(r["cpu_s"] for r in good)
        row["stages_r"] = {
            stage: statistics.median(r["timing"].get(stage, 0.0) for r in good) / reference_s
            for stage in (*STAGES, "total")
        }
        row["outside_stages_r"] = (
            statistics.median(r["wall_s"] - r["timing"].get("total", 0.0) for r in good)
            / reference_s
        )
        row["val_mse"] = statistics.median(r["val_mse"] for r in good)
        row["refine_iterations"] = [r["refine_iterations"] for r in good]
    return row


def table(rows: list[dict], reference_s: float) -> str:
    """The rows as a markdown table: median wall in seconds and R, stages in R."""
    header = ["case", "load", "runs", "wall s (range)", "wall R", *(f"{s} R" for s in STAGES)]
    header += ["outside stages R", "LM iterations", "val_mse"]
    lines = [f"reference_s = {reference_s:.3f} s (machine_speed.py, this session)", ""]
    lines += ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['case']} | error: {row['error'][-80:]} |")
            continue
        low, high = row["wall_range_s"]
        cells = [
            row["case"],
            "busy process" if row["load"] else "alone",
            str(row["runs"]),
            f"{row['wall_s']:.2f} ({low:.2f}-{high:.2f})",
            f"{row['wall_r']:.2f}",
        ]
        if "stages_r" in row:
            cells += [f"{row['stages_r'][stage]:.2f}" for stage in STAGES]
            cells += [f"{row['outside_stages_r']:.2f}"]
            cells += [",".join(str(i) for i in row["refine_iterations"]), f"{row['val_mse']:.3g}"]
        else:
            cells += [""] * (len(STAGES) + 3)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="demo,first,hand,finger,knee,knee3,light")
    parser.add_argument("--repeats", type=int, default=3, help="runs per case (the median)")
    parser.add_argument("--recordings", type=int, default=10, help="knee3: recordings")
    parser.add_argument("--load", action="store_true", help="also run next to a busy process")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--reference-s", type=float, default=None, help="skip machine_speed.py")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("extra", nargs="*", help="options passed to kinid identify")
    args = parser.parse_args(argv)
    if args.threads is not None:
        os.environ["KINID_THREADS"] = str(args.threads)
    reference_s = args.reference_s or reference_seconds()
    print(f"reference_s={reference_s:.3f}", file=sys.stderr, flush=True)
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
            if case == "light":
                for name in LIGHT:
                    runs = [run_light(name) for _ in range(args.repeats)]
                    rows.append(summary(f"kinid {name}", runs, reference_s))
                    print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
                continue
            for load in (False, True) if args.load else (False,):
                if case == "first":
                    runs = [
                        run_case("demo", Path(tmp), args.extra, load, first=True)
                        for _ in range(args.repeats)
                    ]
                    compileall.compile_dir(REPO / "kinid", quiet=1)  # warm again for the rest
                    compileall.compile_dir(REPO / "plugins", quiet=1)
                elif case == "knee3":  # one run per recording, the median over recordings
                    runs = [
                        run_case(case, Path(tmp), args.extra, load, seed)
                        for seed in range(args.recordings)
                    ]
                else:
                    runs = [
                        run_case(case, Path(tmp), args.extra, load) for _ in range(args.repeats)
                    ]
                rows.append(
                    summary("demo (first run)" if case == "first" else case, runs, reference_s)
                )
                rows[-1]["all_runs"] = runs
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(table(rows, reference_s))
    if args.out is not None:
        payload = {"reference_s": reference_s, "rows": rows}
        args.out.write_text(json.dumps(payload, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
