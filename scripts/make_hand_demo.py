"""Regenerate ``models/hand_demo.npz`` and ``models/hand_demo_truth.json``.

The demo recording is simulated from a "true" hand that differs from ``models/hand.urdf``: every
joint axis is tilted by 6° in a random direction and every pivot moved by 3 mm (seed 0), so
``kinid identify --robot models/hand.urdf --data models/hand_demo.npz`` has real work to do.
1500 frames at 20 Hz (75 s of motion, so the held-out last 10 % is no extrapolation),
0.3 mm / 0.1° noise, the seven bodies the real hand recording tracks.
Stored as compressed float32 to keep the repository small.

    python scripts/make_hand_demo.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import kinid
from kinid.tools.simulate import perturb

REPO = Path(__file__).resolve().parents[1]
BODIES = ["ZF_MCP", "ZF_PIP2", "ZF_PIP1", "ZF_DIP", "DAU_MCP", "DAU_PIP", "DAU_DIP"]


def main() -> None:
    model = perturb(kinid.load_robot(REPO / "models" / "hand.urdf"), 6.0, 3.0, seed=0)
    recording, truth, _ = kinid.simulate(
        model, 1500, rate=20.0, noise_mm=0.3, noise_deg=0.1, seed=0, track=BODIES
    )
    arrays = {name: pose.astype(np.float32) for name, pose in recording.poses.items()}
    np.savez_compressed(REPO / "models" / "hand_demo.npz", time=recording.time, **arrays)
    truth["simulation"]["model"] = "models/hand.urdf, axes tilted 6° and pivots moved 3 mm (seed 0)"
    (REPO / "models" / "hand_demo_truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    print(f"wrote models/hand_demo.npz ({recording.summary()})")


if __name__ == "__main__":
    main()
