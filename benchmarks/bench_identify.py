"""Accuracy benchmark of ``kinid identify`` at its default settings.

1. The real hand of ``../shared/data/hand_testbench`` (``hand_init.xml`` + ``poses.npz``, 7 hinges)
   with each regularizer and several seeds, against the reference paper's Table I.
2. The synthetic 1-DOF knee of the identify issue (5000 frames, 0.5 mm / 0.2° noise, start axis
   8° off): axis and line errors per regularizer.

Runs go two at a time in separate processes (one thread each). Prints a markdown table.

    python benchmarks/bench_identify.py [--seeds 3] [--epochs 300] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HAND = REPO.parent / "shared" / "data" / "hand_testbench"
PAPER = {"ae": 9.6e-5, "ica": 3.0e-3, "vae": 1.6e-4}


def _kinid(*args: str) -> None:
    env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    cmd = [sys.executable, "-m", "kinid", *args]
    subprocess.run(cmd, check=True, env=env, cwd=REPO, capture_output=True)


def _hand_run(reg: str, seed: int, epochs: int, out: Path) -> dict:
    target = out / f"hand-{reg}-{seed}"
    _kinid(
        "identify",
        "--robot",
        str(HAND / "hand_init.xml"),
        "--data",
        str(HAND / "poses.npz"),
        "--reg",
        reg,
        "--seed",
        str(seed),
        "--epochs",
        str(epochs),
        "--init",
        "file",  # the paper's protocol: the autoencoder alone, from the file's geometry
        "--no-refine",
        "--out",
        str(target),
        "-q",
    )
    return json.loads((target / "report.json").read_text())


def _tilted_start(out: Path) -> Path:
    import numpy as np
    import torch

    import kinid
    from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix

    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    joint = model.joint("knee_flexion")
    with torch.no_grad():
        axis = joint.axis.numpy()
        normal = np.cross(axis, [1.0, 0.0, 0.0])
        normal /= np.linalg.norm(normal)
        joint.axis_raw.copy_(
            torch.tensor(np_quat_to_matrix(np_axis_angle_quat(normal, math.radians(8.0))) @ axis)
        )
        joint.point.add_(torch.tensor([0.01, 0.0, 0.0]))
    path = out / "knee_start.urdf"
    model.to_urdf(path)
    return path


def _knee_errors(report: dict, truth: dict) -> tuple[float, float]:
    import numpy as np

    t, r = truth["joints"]["knee_flexion"], report["joints"]["knee_flexion"]
    a, b = np.array(t["axis_in_parent"]), np.array(r["axis_in_parent"])
    angle = math.degrees(math.acos(min(1.0, abs(float(a @ b)))))
    d = np.array(t["point_in_parent"]) - np.array(r["point_in_parent"])
    return angle, 1e3 * float(np.linalg.norm(d - (d @ b) * b))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--epochs", type=int, default=300)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="kinid-bench-"))
    regs = ["ae", "ica", "vae"]
    with ThreadPoolExecutor(args.jobs) as pool:
        hand = {
            (reg, seed): pool.submit(_hand_run, reg, seed, args.epochs, out)
            for reg in regs
            for seed in range(args.seeds)
        }
        _kinid(
            "simulate",
            "--robot",
            str(REPO / "models" / "knee_1dof.urdf"),
            "--out",
            str(out / "knee"),
            "--frames",
            "5000",
            "--noise-mm",
            "0.5",
            "--noise-deg",
            "0.2",
        )
        start = _tilted_start(out)
        knee = {}
        for reg in regs:

            def knee_run(reg=reg):
                target = out / f"knee-{reg}"
                _kinid(
                    "identify",
                    "--robot",
                    str(start),
                    "--data",
                    str(out / "knee" / "data.npz"),
                    "--reg",
                    reg,
                    "--init",
                    "file",  # measure the autoencoder, not the functional start
                    "--no-refine",
                    "--epochs",
                    "300",
                    "--out",
                    str(target),
                    "-q",
                )
                return json.loads((target / "report.json").read_text())

            knee[reg] = pool.submit(knee_run)
        hand = {k: v.result() for k, v in hand.items()}
        knee = {k: v.result() for k, v in knee.items()}
    truth = json.loads((out / "knee" / "truth.json").read_text())

    def stats(values):
        mean = statistics.fmean(values)
        std = statistics.stdev(values) if len(values) > 1 else 0.0
        return mean, std

    print(f"Hand (real, {args.seeds} seeds, {args.epochs} epochs): val_mse mean ± std\n")
    print("| reg | val_mse | paper | position RMSE (mm) | rotation RMSE (deg) | time (s) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for reg in regs:
        reports = [hand[(reg, s)] for s in range(args.seeds)]
        mse = stats([r["metrics"]["val_mse"] for r in reports])
        pos = stats([r["metrics"]["val_pos_rmse_mm"] for r in reports])
        rot = stats([r["metrics"]["val_rot_rmse_deg"] for r in reports])
        wall = stats([r["timing"]["total"] for r in reports])
        print(
            f"| {reg} | {mse[0]:.3g} ± {mse[1]:.2g} | {PAPER[reg]:.2g} "
            f"| {pos[0]:.2f} ± {pos[1]:.2f} | {rot[0]:.2f} ± {rot[1]:.2f} | {wall[0]:.0f} |"
        )
    print("\nSynthetic 1-DOF knee (5000 frames, 0.5 mm / 0.2°, start axis 8° off):\n")
    print("| reg | axis error (deg) | line error (mm) | val_mse | time (s) |")
    print("| --- | --- | --- | --- | --- |")
    for reg in regs:
        angle, line = _knee_errors(knee[reg], truth)
        print(
            f"| {reg} | {angle:.3f} | {line:.3f} | {knee[reg]['metrics']['val_mse']:.3g} |"
            f" {knee[reg]['timing']['total']:.0f} |"
        )
    print(f"\n(outputs in {out})")


if __name__ == "__main__":
    main()
