"""The real knee as a single hinge: axis per recording, spread, and what a hinge cannot explain.

For each knee testbench recording (``../shared/data/knee_testbench``), identify
``models/knee_1dof.urdf`` (``base`` → femur, ``tool`` → tibia) with the functional start and
the autoencoder alone (``--no-refine``) with a 60 s training budget, and report the flexion
axis in the femur (base cluster) frame, the functional
start's planarity (the share of the relative rotation along one axis: 1 for a perfect hinge) and
pivot RMS, and the residual errors a single hinge leaves. The spread of the axis between
recordings bounds its uncertainty from above: the recordings differ in implant condition, so part
of it is real.

    python benchmarks/knee_hinge.py
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
KNEE = REPO.parent / "shared" / "data" / "knee_testbench"


def main() -> None:
    out = Path(tempfile.mkdtemp(prefix="kinid-knee-"))
    rows, axes = [], []
    for data in sorted(KNEE.glob("*.csv")):
        target = out / data.stem
        subprocess.run(
            [
                sys.executable,
                "-m",
                "kinid",
                "identify",
                "--robot",
                str(REPO / "models" / "knee_1dof.urdf"),
                "--data",
                str(data),
                "--map",
                "base=femur",
                "--map",
                "tool=tibia",
                "--time-budget",
                "60",
                "--epochs",
                "300",
                "--no-refine",  # the autoencoder alone, as docs/results.md's table was
                "--out",
                str(target),
                "-q",
            ],
            check=True,
            cwd=REPO,
        )
        report = json.loads((target / "report.json").read_text())
        joint = report["joints"]["knee_flexion"]
        axis = np.array(joint["axis_in_parent"])
        axis *= np.sign(axis[np.argmax(np.abs(axis))])
        axes.append(axis)
        m, guess = report["metrics"], report["initial_guess"]["pairs"]["tibia"]
        rows.append(
            f"| {data.stem} | {report['data']['frames']} | {' '.join(f'{v:+.3f}' for v in axis)} | "
            f"{guess['axis_planarity']:.4f} | {guess['pivot_rms_mm']:.2f} | "
            f"{m['train_pos_rmse_mm']:.2f} / {m['train_rot_rmse_deg']:.2f} | "
            f"{m['val_pos_rmse_mm']:.2f} / {m['val_rot_rmse_deg']:.2f} | {m['val_mse']:.3g} |"
        )
    mean = np.mean(axes, axis=0)
    mean /= np.linalg.norm(mean)
    spread = [math.degrees(math.acos(min(1.0, abs(float(a @ mean))))) for a in axes]
    print(
        "| recording | frames | flexion axis in femur (base) frame | planarity | pivot RMS (mm) "
        "| train mm / deg | val mm / deg | val_mse |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))
    print(
        f"\naxis spread between recordings: {np.mean(spread):.2f}° mean, {max(spread):.2f}° max"
        f" from the mean axis {' '.join(f'{v:+.3f}' for v in mean)}"
    )
    print(f"(outputs in {out})")


if __name__ == "__main__":
    main()
