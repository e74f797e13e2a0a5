"""Robot calibration with a known truth: joint readings plus a measured flange.

For each arm (the 6-DOF arm in ``models/`` and Universal Robots' UR5 from example-robot-data,
a published description in the ``test`` extra) and each measurement of the flange — (a) a
motion-capture pose with 0.5 mm / 0.2° noise, (b) a laser tracker's reflector with 0.05 mm
noise — over ``--seeds`` independent recordings:

- the truth is the file's robot with every joint axis tilted 0.5° and every joint point moved
  2 mm (:func:`kinid.tools.simulate.perturb`), the readings' offsets uniform in ±1°;
- ``--poses`` configurations sampled uniformly in joint space
  (:func:`kinid.tools.calibration_sim.simulate_calibration`); the robot's base is placed at an
  unknown pose in the instrument's frame and the tracker at an unknown place on the flange;
- kinid starts from the file (default settings) and from the truth (the noise floor: the same
  estimator, the readings' true offsets folded in);
- the determined quantities are each joint's axis and line at the raw zero in the
  instrument's frame and, with a measured flange pose, in the flange cluster's frame
  (``joints`` of ``report.json``); their errors against the truth, the
  floor (RMS over the seeds of the truth-started errors), the share over three reported
  standard errors, and the held-out position RMS on 500 new configurations against the
  measurement noise (3D: √3 × the per-axis noise) are printed as a Markdown table;
- once per case, the same data without the joint readings: kinid must report the joints not
  determined.

Run: ``python benchmarks/bench_calibration.py [--seeds 10] [--poses 500]``; about 2 minutes per
seed on 2 cores.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import importlib.metadata
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import kinid  # noqa: E402
from kinid.identify.config import IdentifyConfig  # noqa: E402
from kinid.identify.gauges.calibration import fold_into_origin  # noqa: E402
from kinid.tools.calibration_sim import joint_space_samples, simulate_calibration  # noqa: E402
from kinid.tools.evaluate import compare_joints  # noqa: E402
from kinid.tools.simulate import perturb  # noqa: E402

run_module = importlib.import_module("kinid.identify.run")

NOISE = {"pose": (0.5, 0.2), "point": (0.05, 0.0)}
"""Per measurement: position noise per axis (mm), rotation noise per axis (deg)."""


def _ur5() -> Path:
    for entry in importlib.metadata.files("example-robot-data") or []:
        if str(entry).endswith("ur_description/urdf/ur5_robot.urdf"):
            return Path(str(entry.locate()))
    raise SystemExit("example-robot-data is not installed: pip install -e '.[test]'")


ARMS = {"arm_6dof": (REPO / "models" / "arm_6dof.urdf", "flange"), "ur5": (None, "tool0")}


def _load(arm: str):
    path, flange = ARMS[arm]
    return kinid.load_robot(path or _ur5()), flange


def _fold_offsets(model, offsets: np.ndarray):
    """A copy of ``model`` whose coordinates are the raw readings (the true offsets folded)."""
    out = copy.deepcopy(model)
    for name in out.joint_names:  # the arms' joints: one hinge per coordinate, named alike
        fold_into_origin(out, name, float(offsets[out.joint_names.index(name)]))
    return out


def _line_errors(report: dict, true: dict) -> dict[str, tuple[float, float]]:
    """Per joint and measured frame: axis angle (deg) and line distance (mm) from the truth.

    ``kinid evaluate``'s errors (every line counts in a calibration that reads every joint);
    keys ``joint`` for the parent side (the instrument's world, or the base's cluster) and
    ``joint@child`` for the flange's cluster where it is a frame (a measured flange pose).
    """
    out = {}
    for name, sides in compare_joints(report, {"joints": true}).items():
        for side, error in sides.items():
            if error is not None:
                key = name if side == "parent" else f"{name}@child"
                out[key] = (error["axis_deg"], error["line_mm"])
    return out


def _held_out(run, truth_model, truth: dict, flange: str, seed: int, noise_mm: float) -> tuple:
    """Held-out 3D position RMS of the calibrated model, against the measurements and the truth."""
    rng = np.random.default_rng([seed, 7])
    q = joint_space_samples(truth_model, 500, rng)
    readings = torch.tensor(q - truth["offsets"])
    with torch.no_grad():
        true_pose = (
            truth["registration"]
            @ truth_model(torch.tensor(q), frames=[flange])[flange].double().numpy()
            @ truth["tracker"]
        )
        pred = run.chain(torch.zeros_like(readings), None, readings)
    predicted = pred[:, run.chain.bodies.index(flange), :, 3].double().numpy()
    measured = true_pose[:, :3, 3] + rng.normal(0.0, 1e-3 * noise_mm, size=(500, 3))
    rms_measured = 1e3 * math.sqrt(np.mean(np.sum((predicted - measured) ** 2, axis=1)))
    rms_truth = 1e3 * math.sqrt(np.mean(np.sum((predicted - true_pose[:, :3, 3]) ** 2, axis=1)))
    return rms_measured, rms_truth


def one_case(arm: str, measure: str, seed: int, poses: int, base: bool = False) -> dict:
    nominal, flange = _load(arm)
    truth_model = perturb(nominal, 0.5, 2.0, seed=seed)
    noise_mm, noise_deg = NOISE[measure]
    recording, truth = simulate_calibration(
        truth_model,
        flange,
        poses,
        measure=measure,
        noise_mm=noise_mm,
        noise_deg=noise_deg,
        seed=seed,
    )
    began = time.perf_counter()
    run = run_module.identify(nominal, recording, IdentifyConfig())
    seconds = time.perf_counter() - began
    errors = _line_errors(run.report, truth["joints"])
    z = []
    for key, (angle, distance) in errors.items():
        name, _, child = key.partition("@")
        side = "child" if child else "parent"
        std = run.report["joints"][name]["std"]
        z += [angle / std[f"axis_in_{side}_deg"], distance / std[f"point_in_{side}_mm"]]
    held = _held_out(run, truth_model, truth, flange, seed, noise_mm)
    # the floor: the same estimator from the truth (offsets folded, readings = true q)
    floor_start = _fold_offsets(truth_model, truth["offsets"])
    floor_run = run_module.identify(floor_start, recording, IdentifyConfig())
    floor = _line_errors(floor_run.report, truth["joints"])
    return {
        "errors": errors,
        "floor": floor,
        "z": z,
        "held": held,
        "seconds": seconds,
        "base": base,
    }


def without_readings(arm: str, measure: str, poses: int) -> str:
    """The verdicts of a run on the same data without the joint readings."""
    nominal, flange = _load(arm)
    noise_mm, noise_deg = NOISE[measure]
    recording, _ = simulate_calibration(
        perturb(nominal, 0.5, 2.0, seed=0),
        flange,
        poses,
        measure=measure,
        noise_mm=noise_mm,
        noise_deg=noise_deg,
        seed=0,
    )
    bare = kinid.Recording.from_arrays(recording.poses, recording.time, points=recording.points)
    try:
        run = run_module.identify(nominal, bare, IdentifyConfig(explore=False))
    except kinid.KinidError as exc:
        return f"refused: {exc}"
    verdicts = {e.get("identifiability", "?").split(":")[0] for e in run.report["joints"].values()}
    return ", ".join(sorted(verdicts))


def _row(arm: str, measure: str, poses: int, results: list[dict], unread: str) -> str:
    joints = list(results[0]["errors"])
    rms = {
        (name, k, key): math.sqrt(np.mean([r[key][name][k] ** 2 for r in results]))
        for name in joints
        for k in (0, 1)
        for key in ("errors", "floor")
    }
    parts = []
    for k, unit in ((0, "°"), (1, " mm")):
        largest = max(joints, key=lambda n: rms[(n, k, "errors")])
        ratio = max(rms[(n, k, "errors")] / max(rms[(n, k, "floor")], 1e-12) for n in joints)
        parts.append(
            f"{rms[(largest, k, 'errors')]:.2g}{unit} ({largest}; floor "
            f"{rms[(largest, k, 'floor')]:.2g}{unit}) | {ratio:.2f}"
        )
    z = np.concatenate([r["z"] for r in results])
    noise = math.sqrt(3) * NOISE[measure][0]
    held = [r["held"][0] / noise for r in results]
    seconds = float(np.median([r["seconds"] for r in results]))
    base = " + base" if results[0].get("base") else ""
    label = (
        f"pose {NOISE[measure][0]} mm / {NOISE[measure][1]}°"
        if measure == "pose"
        else f"point {NOISE[measure][0]} mm"
    )
    return (
        f"| {arm} | {label}{base} | {poses} | {len(results)} | {parts[0]} | {parts[1]} | "
        f"{100 * np.mean(z > 3):.1f} % | {np.mean(held):.3f} ({max(held):.3f}) | "
        f"{np.mean([r['held'][1] for r in results]):.3f} | {seconds:.1f} | {unread} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--poses", default="500", help="comma-separated pose counts")
    parser.add_argument("--arms", default="arm_6dof,ur5")
    parser.add_argument("--measures", default="pose,point")
    parser.add_argument("--base", action="store_true", help="also track the (static) base")
    parser.add_argument("--skip-unread", action="store_true", help="skip the no-readings runs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        "| arm | flange measured | poses | runs | largest axis error, RMS over runs | worst "
        "axis error / floor | largest line error, RMS | worst line error / floor | share > 3 "
        "std | held-out RMS / noise, mean (worst) | held-out vs truth (mm) | wall time per run "
        "(s, median) | without readings |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for arm in args.arms.split(","):
        for measure in args.measures.split(","):
            for poses in (int(p) for p in args.poses.split(",")):
                results = [one_case(arm, measure, s, poses, args.base) for s in range(args.seeds)]
                unread = "-" if args.skip_unread else without_readings(arm, measure, poses)
                print(_row(arm, measure, poses, results, unread), flush=True)


if __name__ == "__main__":
    main()
