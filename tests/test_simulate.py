"""Synthetic recordings: motion inside the limits, smooth, noise of the stated size, seeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

import kinid
from kinid.tools.simulate import default_tracked_bodies, perturb, simulate

from .conftest import REPO


def _model(name="arm_6dof.urdf"):
    return kinid.load_robot(REPO / "models" / name)


def test_motion_stays_inside_the_limits_and_is_smooth():
    model = _model()
    _, _, q = simulate(model, 3000, rate=100.0, seed=0)
    ranges = model.joint_ranges().numpy()
    assert (q >= ranges[:, 0]).all() and (q <= ranges[:, 1]).all()
    assert np.abs(np.diff(q, axis=0)).max() < 0.05  # < 3° per 10 ms frame
    assert (q.std(0) > 0.05).all()  # every joint moves


def test_noise_has_the_requested_size():
    model = _model("knee_1dof.urdf")
    clean, _, _ = simulate(model, 4000, noise_mm=0.0, noise_deg=0.0, seed=3)
    noisy, _, _ = simulate(model, 4000, noise_mm=0.5, noise_deg=0.2, seed=3)
    delta = noisy.poses["tibia"][:, :3, 3] - clean.poses["tibia"][:, :3, 3]
    assert math.isclose(delta.std() * 1e3, 0.5, rel_tol=0.05)
    rel = np.einsum(
        "mji,mjk->mik", clean.poses["tibia"][:, :3, :3], noisy.poses["tibia"][:, :3, :3]
    )
    skew = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0]], 1) / 2
    assert math.isclose(math.degrees(skew.std()), 0.2, rel_tol=0.05)


def test_seeded_and_truth_in_report_format():
    model = _model("knee_1dof.urdf")
    a, truth, _ = simulate(model, 100, seed=9)
    b, _, _ = simulate(model, 100, seed=9)
    c, _, _ = simulate(model, 100, seed=10)
    assert np.array_equal(a.poses["tibia"], b.poses["tibia"])
    assert not np.array_equal(a.poses["tibia"], c.poses["tibia"])
    joint = truth["joints"]["knee_flexion"]
    assert joint["parent_frame"] == "femur" and joint["child_frame"] == "tibia"
    assert np.allclose(joint["axis_in_child"], model.joint("knee_flexion").axis.detach().numpy())
    assert truth["simulation"]["frames"] == 100 and a.time[1] == pytest.approx(0.01)


def test_default_tracked_bodies_and_bad_arguments():
    assert default_tracked_bodies(_model("knee_1dof.urdf")) == ["femur", "tibia"]
    with pytest.raises(kinid.UnknownNameError, match="tibia"):
        simulate(_model("knee_1dof.urdf"), 10, track=["shin"])
    with pytest.raises(kinid.ConfigError):
        simulate(_model("knee_1dof.urdf"), 0)


def test_dropouts_come_in_gaps_of_the_requested_share():
    model = _model("knee_1dof.urdf")
    clean, _, _ = simulate(model, 5000, seed=4)
    rec, truth, _ = simulate(model, 5000, seed=4, dropout=0.02)
    missing = ~rec.tracked()["tibia"]
    assert 0.02 <= missing.mean() < 0.04
    starts = np.flatnonzero(np.diff(missing.astype(int)) == 1)
    assert len(starts) < missing.sum() / 4  # gaps, not scattered frames
    kept = ~missing
    assert np.array_equal(rec.poses["tibia"][kept], clean.poses["tibia"][kept])  # same stream
    assert truth["simulation"]["dropout"] == 0.02
    with pytest.raises(kinid.ConfigError):
        simulate(model, 10, dropout=1.0)


def test_tracker_offsets_move_the_measured_frames_and_the_truth_with_them():
    model = _model("knee_1dof.urdf")
    plain, plain_truth, _ = simulate(model, 200, seed=5, noise_mm=0.0, noise_deg=0.0)
    rec, truth, _ = simulate(model, 200, seed=5, noise_mm=0.0, noise_deg=0.0, tracker_offsets=True)
    offsets = {k: np.array(v) for k, v in truth["simulation"]["tracker_offsets"].items()}
    for body in ("femur", "tibia"):
        assert np.allclose(rec.poses[body], plain.poses[body] @ offsets[body], atol=1e-12)
        rot = offsets[body][:3, :3]
        angle = math.degrees(math.acos((np.trace(rot) - 1) / 2))
        assert angle <= 25.0 + 1e-9 and np.linalg.norm(offsets[body][:3, 3]) <= 0.03 + 1e-12
    tibia = offsets["tibia"]
    axis_plain = np.array(plain_truth["joints"]["knee_flexion"]["axis_in_child"])
    axis = np.array(truth["joints"]["knee_flexion"]["axis_in_child"])
    assert np.allclose(axis, tibia[:3, :3].T @ axis_plain, atol=1e-12)


def test_perturb_tilts_every_axis_by_the_given_angle():
    model = _model("arm_6dof.urdf")
    start = perturb(model, 10.0, 5.0, seed=1)
    tilted = 0
    for name, joint in model.joints().items():
        for before, after in zip(joint.lines(), start.joint(name).lines(), strict=True):
            a, b = before.axis, after.axis
            assert math.degrees(math.acos(min(1.0, float(a @ b)))) == pytest.approx(10.0, abs=1e-9)
            assert np.linalg.norm(after.point - before.point) == pytest.approx(0.005, abs=1e-12)
            tilted += 1
    assert tilted == 6


def test_perturb_leaves_a_slide_s_anchor_and_moves_a_ball_s_centre():
    model = kinid.load_robot(REPO / "tests" / "models" / "mjcf" / "radian_free.xml")
    start = perturb(model, 5.0, 3.0, seed=2)
    for name, joint in model.joints().items():
        for before, after in zip(joint.lines(), start.joint(name).lines(), strict=True):
            shift = 1e3 * np.linalg.norm(after.point - before.point)
            assert shift == pytest.approx(0.0 if before.kind == "translation" else 3.0, abs=1e-9)
            if before.axis is not None:
                angle = math.degrees(math.acos(min(1.0, float(before.axis @ after.axis))))
                assert angle == pytest.approx(5.0, abs=1e-9)
