"""The noise floor: a simulated recording refined from its truth."""

from __future__ import annotations

import kinid
from kinid.tools.evaluate import compare_joints, summary
from kinid.tools.noise_floor import noise_floor

from .conftest import REPO


def _floor(noise_mm: float, noise_deg: float):
    path = REPO / "models" / "knee_1dof.urdf"
    recording, truth, q = kinid.simulate(
        kinid.load_robot(path),
        600,
        noise_mm=noise_mm,
        noise_deg=noise_deg,
        seed=2,
        tracker_offsets=True,
    )
    return noise_floor(kinid.load_robot(path), recording, truth, q), truth


def test_noise_free_data_keep_the_floor_on_the_truth():
    floor, truth = _floor(0.0, 0.0)
    errors = summary(compare_joints({"joints": floor.joints}, truth))
    assert errors["max_axis_deg"] < 1e-6 and errors["max_line_mm"] < 1e-6
    assert floor.outcome.converged


def test_with_noise_the_floor_moves_off_the_truth_within_its_error_bars():
    floor, truth = _floor(0.5, 0.2)
    errors = compare_joints({"joints": floor.joints}, truth)["knee_flexion"]
    std = floor.joints["knee_flexion"]["std"]
    for side in ("parent", "child"):
        assert 0.0 < errors[side]["axis_deg"] < 4.0 * std[f"axis_in_{side}_deg"]
        assert 0.0 < errors[side]["line_mm"] < 4.0 * std[f"point_in_{side}_mm"]
