"""A robot calibrated while it moves: the joint readings' time offset to the instrument.

The 6-DOF arm of ``models/`` (the truth: every axis tilted 0.5°, every point moved 2 mm, the
readings' offsets uniform in ±1°) follows a smooth random motion
(:func:`kinid.tools.stream_sim.simulate_moving_calibration`); its joint states stream at 500 Hz
on the robot's clock and a laser tracker samples the flange's reflector at 200 Hz (0.05 mm noise
per axis) on a clock 15 ms behind. Per recording, kinid starts from the file at its defaults:

- ``estimated``: ``--time-offset auto`` (the default: the bag-like streams move, so the offset
  is estimated);
- ``ignored``: ``--time-offset off``, the readings taken at the frames' stamps;
- ``known`` (the floor): the readings sampled at the true offset, ``--time-offset off``.

Printed per case: the offset's error against its reported std, and the held-out RMS of the
reflector predicted from raw readings at 500 new static configurations against the truth (mm),
as ``benchmarks/bench_calibration.py`` measures it; the estimated case's ratio to the floor.

Run: ``python benchmarks/bench_time_offset.py [--seeds 5] [--seconds 20]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import kinid  # noqa: E402
from kinid.identify.config import IdentifyConfig  # noqa: E402
from kinid.identify.run import identify  # noqa: E402
from kinid.recording.streams import sample  # noqa: E402
from kinid.tools.calibration_sim import joint_space_samples  # noqa: E402
from kinid.tools.simulate import perturb  # noqa: E402
from kinid.tools.stream_sim import JOINT_TOPIC, simulate_moving_calibration  # noqa: E402

ARM = REPO / "models" / "arm_6dof.urdf"
FLANGE = "flange"
OFFSET_S = 0.015


def _held_out(run, truth_model, truth: dict, seed: int) -> float:
    """Held-out 3D position RMS (mm) of the reflector from raw readings, against the truth."""
    rng = np.random.default_rng([seed, 7])
    q = joint_space_samples(truth_model, 500, rng)
    readings = torch.tensor(q - truth["offsets"])
    with torch.no_grad():
        world = truth_model(torch.tensor(q), frames=[FLANGE])[FLANGE].double().numpy()
        pred = run.chain(torch.zeros_like(readings), None, readings)
    true = (truth["registration"] @ world @ truth["tracker"])[:, :3, 3]
    predicted = pred[:, run.chain.bodies.index(FLANGE), :, 3].double().numpy()
    return 1e3 * math.sqrt(np.mean(np.sum((predicted - true) ** 2, axis=1)))


def _known(recording: kinid.Recording) -> kinid.Recording:
    """The recording with its readings sampled at the true offset (the clocks fixed)."""
    joints = {
        name: sample(stream, recording.time + OFFSET_S)[0]
        for name, stream in recording.joint_streams.items()
    }
    return kinid.Recording.from_arrays(
        recording.poses, recording.time, points=recording.points, joints=joints
    )


def one(seed: int, seconds: float) -> dict:
    nominal = kinid.load_robot(ARM)
    truth_model = perturb(nominal, 0.5, 2.0, seed=seed)
    recording, truth = simulate_moving_calibration(
        truth_model,
        FLANGE,
        seconds,
        tracker_hz=200.0,
        joint_hz=500.0,
        time_offset_s=OFFSET_S,
        seed=seed,
    )
    out = {}
    for case, data, mode in (
        ("estimated", recording, "auto"),
        ("ignored", recording, "off"),
        ("known", _known(recording), "off"),
    ):
        began = time.perf_counter()
        run = identify(kinid.load_robot(ARM), data, IdentifyConfig(time_offset=mode))
        entry = {
            "seconds": time.perf_counter() - began,
            "held_mm": _held_out(run, truth_model, truth, seed),
        }
        offsets = run.report["time_offsets"]
        if offsets:
            found = offsets[JOINT_TOPIC]
            entry["offset_ms"], entry["std_ms"] = found["offset_ms"], found["std_ms"]
        out[case] = entry
        print(f"seed {seed} {case}: {entry}", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = [one(s, args.seconds) for s in range(args.first_seed, args.first_seed + args.seeds)]
    z = [(r["estimated"]["offset_ms"] - 1e3 * OFFSET_S) / r["estimated"]["std_ms"] for r in results]
    ratio = [r["estimated"]["held_mm"] / r["known"]["held_mm"] for r in results]
    print()
    print("| case | held-out RMS (mm), median [max] | offset error / std | seconds, median |")
    print("| --- | --- | --- | --- |")
    for case in ("estimated", "known", "ignored"):
        held = [r[case]["held_mm"] for r in results]
        zs = f"{max(abs(v) for v in z):.2f} (max)" if case == "estimated" else "—"
        secs = statistics.median(r[case]["seconds"] for r in results)
        print(f"| {case} | {statistics.median(held):.4f} [{max(held):.4f}] | {zs} | {secs:.1f} |")
    print(
        f"\nestimated / known held-out RMS: median {statistics.median(ratio):.3f}, "
        f"max {max(ratio):.3f}; |offset error| / std: " + ", ".join(f"{v:.2f}" for v in z)
    )
    stds = [r["estimated"]["std_ms"] for r in results]
    print(f"offset std: median {statistics.median(stds):.4f} ms")


if __name__ == "__main__":
    main()
