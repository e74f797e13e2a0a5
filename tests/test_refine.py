"""Levenberg-Marquardt refinement of geometry and angles."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

import kinid
from kinid.identify.learning.training import TrainSettings, encode_frames
from kinid.identify.refinement.arrow import Normal, newton_decrement
from kinid.identify.refinement.refine import refine
from kinid.identify.run import IdentifyConfig, identify
from kinid.identify.uncertainty.diagnostics import identifiability
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.tools.evaluate import compare_joints, summary
from kinid.tools.noise_floor import noise_floor
from kinid.tools.simulate import perturb

from .conftest import REPO


def _start_and_data(noise_mm=0.5, noise_deg=0.2):
    true = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, truth, q = kinid.simulate(
        true, 1500, noise_mm=noise_mm, noise_deg=noise_deg, seed=3, tracker_offsets=True
    )
    return perturb(true, 3.0, 3.0, seed=1), recording, truth, q


def test_noise_free_data_is_reproduced_exactly_from_a_perturbed_start():
    start, recording, truth, _ = _start_and_data(0.0, 0.0)
    config = IdentifyConfig(init="functional", warmup_epochs=5, train=TrainSettings(epochs=0))
    run = identify(start, recording, config)
    dataset = run.dataset
    batch = dataset.batch(dataset.train_frames)
    q0, _ = encode_frames(run.encoder, run.chain, dataset, dataset.train_frames)
    q, outcome = refine(run.chain, run.geometry, batch, q0)
    assert outcome.converged and outcome.cost_end < 1e-12 * max(outcome.cost_start, 1.0)
    pred = run.chain(q, batch.anchor)
    assert torch.allclose(pred, batch.world, atol=1e-8)
    tracked = dict(zip(run.chain.bodies, run.chain.trackers, strict=True))
    report = {"joints": joint_geometry(run.model, tracked)}
    total = summary(compare_joints(report, truth))
    assert total["max_axis_deg"] < 1e-6 and total["max_line_mm"] < 1e-6


def test_refine_stage_runs_in_identify_and_is_reported():
    start, recording, truth, _ = _start_and_data()
    config = IdentifyConfig(refine=True, warmup_epochs=5, train=TrainSettings(epochs=3))
    run = identify(start, recording, config)
    info = run.report["refinement"]
    assert info["iterations"] >= 1 and info["cost_end"] <= info["cost_start"]
    total = summary(compare_joints(run.report, truth))
    assert total["max_axis_deg"] < 0.5 and total["max_line_mm"] < 0.5
    assert np.isfinite(run.report["metrics"]["val_mse"])
    plain = identify(
        perturb(kinid.load_robot(REPO / "models" / "knee_1dof.urdf"), 3.0, 3.0, seed=1),
        recording,
        IdentifyConfig(refine=False, warmup_epochs=5, train=TrainSettings(epochs=3)),
    )
    assert plain.report["refinement"] is None
    assert "std" not in plain.report["joints"]["knee_flexion"]


def test_reported_standard_errors_match_the_spread_over_repeated_simulations():
    """Six independent recordings: the errors divided by the reported std have an RMS near 1."""
    true = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    z_axis, z_line = [], []
    for seed in range(6):
        recording, truth, _ = kinid.simulate(
            true, 800, noise_mm=0.5, noise_deg=0.2, seed=100 + seed, tracker_offsets=True
        )
        config = IdentifyConfig(
            refine=True, warmup_epochs=3, val_fraction=0.05, train=TrainSettings(epochs=0)
        )
        run = identify(perturb(true, 3.0, 3.0, seed=seed), recording, config)
        entry = run.report["joints"]["knee_flexion"]
        errors = compare_joints(run.report, truth)["knee_flexion"]
        for side in ("parent", "child"):
            z_axis.append(errors[side]["axis_deg"] / entry["std"][f"axis_in_{side}_deg"])
            z_line.append(errors[side]["line_mm"] / entry["std"][f"point_in_{side}_mm"])
    # the axis error is the norm of a 2-D error, so its RMS z is about 1 when calibrated
    rms_axis = float(np.sqrt(np.mean(np.square(z_axis))))
    rms_line = float(np.sqrt(np.mean(np.square(z_line))))
    assert 0.4 < rms_axis < 2.5, z_axis
    assert 0.4 < rms_line < 2.5, z_line
    assert max(z_axis + z_line) < 4.0  # never far outside the reported error bars


def test_a_joint_the_data_does_not_move_is_reported_poorly_determined():
    """The 2-DOF knee with its rotation held (nearly) still: that axis is not identifiable."""

    true = kinid.load_robot(REPO / "models" / "knee_2dof.xml")
    true.joint("knee_rotation").range = (-0.0005, 0.0005)  # simulate keeps inside the range
    recording, _, _ = kinid.simulate(true, 800, seed=2, track=["femur", "tibia"])
    # without the exploration: it finds an optimum 420 residual variances lower where both
    # hinges share the motion, and the still one is then poorly determined for another cause
    config = IdentifyConfig(
        refine=True, explore=False, warmup_epochs=3, train=TrainSettings(epochs=2)
    )
    run = identify(kinid.load_robot(REPO / "models" / "knee_2dof.xml"), recording, config)
    joints = run.report["joints"]
    # which of the two hinges carries the flexion is not determined by such data (either can,
    # its axis on the motion's): the one that moves is well determined, the still one is not
    verdicts = {name: joints[name]["identifiability"] for name in ("knee_flexion", "knee_rotation")}
    moving = min(verdicts, key=lambda name: -joints[name]["range_of_motion_deg"])
    still = next(name for name in verdicts if name != moving)
    assert verdicts[moving] == "well determined", verdicts
    assert verdicts[still].startswith("poorly determined"), verdicts
    assert "moves only" in verdicts[still]
    assert joints[still]["range_of_motion_deg"] < 5.0  # encoded angles, so not 0
    assert joints[moving]["range_of_motion_deg"] > 30.0
    assert joints["knee_flexion"]["nearest_axis"]["joint"] == "knee_rotation"
    assert identifiability({"axis_in_parent_deg": 0.1, "point_in_parent_mm": 0.2}) == (
        "well determined"
    )


def test_a_multi_line_joint_is_as_well_determined_as_its_worst_line_on_its_better_side():
    inf = float("inf")
    two_lines = {
        "axes_in_parent_deg": [0.1, inf],  # line 1 turns with line 0's angle seen from above
        "axes_in_child_deg": [inf, 0.2],
        "points_in_parent_mm": [0.1, 0.1],
        "points_in_child_mm": [0.1, 0.1],
    }
    assert identifiability(two_lines) == "well determined"
    two_lines["axes_in_child_deg"] = [inf, 3.0]
    assert identifiability(two_lines).startswith("poorly determined: axis std 3° > 2°")
    two_lines["axes_in_child_deg"] = [inf, inf]
    assert identifiability(two_lines).startswith("not determined by the data")


def test_the_refinement_in_small_frame_chunks_equals_one_chunk():
    """Memory is bounded by chunking the frames; the steps must not change with the chunk."""
    from kinid.identify.refinement.refine import RefineSettings

    start, recording, _, _ = _start_and_data()
    config = IdentifyConfig(refine=False, warmup_epochs=3, train=TrainSettings(epochs=0))
    results = []
    for chunk_elements in (10**9, 20_000):
        run = identify(copy.deepcopy(start), recording, config)
        batch = run.dataset.batch(run.dataset.train_frames)
        q0, _ = encode_frames(run.encoder, run.chain, run.dataset, run.dataset.train_frames)
        settings = RefineSettings(max_iterations=3, chunk_elements=chunk_elements)
        q, outcome = refine(run.chain, run.geometry, batch, q0, settings)
        results.append((torch.cat([p.detach().reshape(-1) for p in run.geometry]), q, outcome))
    (theta_a, q_a, out_a), (theta_b, q_b, out_b) = results
    assert out_a.iterations == out_b.iterations == 3
    assert torch.allclose(theta_a, theta_b, atol=1e-9) and torch.allclose(q_a, q_b, atol=1e-9)
    assert torch.allclose(out_a.covariance, out_b.covariance, rtol=1e-6, atol=1e-12)


def test_near_parallel_axes_are_reported_as_such():
    """The paper's 2-DOF knee put its two axes nearly parallel: kinid must say so."""
    from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix

    def parallel_knee():
        model = kinid.load_robot(REPO / "models" / "knee_2dof.xml")
        flexion = model.joint("knee_flexion").axis.detach().numpy()
        tilt = np_quat_to_matrix(np_axis_angle_quat(np.cross(flexion, [0.0, 0.0, 1.0]), 0.03))
        with torch.no_grad():
            second = model.joint("knee_rotation")
            second.axis_raw.copy_(torch.as_tensor(tilt @ flexion))
            second.point.add_(torch.tensor([0.0, 0.0, -0.03], dtype=torch.float64))
            second.range = (-0.3, 0.3)
        return model

    recording, _, _ = kinid.simulate(parallel_knee(), 800, seed=4, track=["femur", "tibia"])
    config = IdentifyConfig(warmup_epochs=3, train=TrainSettings(epochs=2))
    run = identify(parallel_knee(), recording, config)
    verdicts = [j["identifiability"] for j in run.report["joints"].values()]
    assert any(v.startswith("poorly determined") and "° from knee_" in v for v in verdicts)


def test_an_arm_tracked_only_at_base_and_flange_is_not_determined():
    """Six angles per frame reach any flange pose: no geometry is singled out by the data.

    The pseudo-inverse would give the free directions zero variance, that is "well determined";
    the report must say the opposite.
    """
    true = kinid.load_robot(REPO / "models" / "arm_6dof.urdf")
    recording, _, _ = kinid.simulate(true, 400, seed=1, track=["base_link", "flange"])
    config = IdentifyConfig(warmup_epochs=2, train=TrainSettings(epochs=2), refine_iterations=15)
    run = identify(perturb(true, 3.0, 3.0, seed=2), recording, config)
    verdicts = {n: j["identifiability"] for n, j in run.report["joints"].items()}
    assert all(not v.startswith("well determined") for v in verdicts.values()), verdicts
    assert any(v.startswith("not determined by the data") for v in verdicts.values()), verdicts


def test_newton_decrement_is_the_gain_of_the_undamped_step_on_a_linear_problem():
    generator = torch.Generator().manual_seed(0)
    frames, d, p = 7, 2, 3
    j_q = torch.randn(frames, 6, d, generator=generator, dtype=torch.float64)
    j_t = torch.randn(frames, 6, p, generator=generator, dtype=torch.float64)
    r = torch.randn(frames, 6, generator=generator, dtype=torch.float64)
    normal = Normal(
        u=j_q.transpose(1, 2) @ j_q,
        w=j_t.transpose(1, 2) @ j_q,
        v=(j_t.transpose(1, 2) @ j_t).sum(0),
        g_q=(j_q.transpose(1, 2) @ r.unsqueeze(-1)).squeeze(-1),
        g_t=(j_t.transpose(1, 2) @ r.unsqueeze(-1)).squeeze(-1).sum(0),
        scores=torch.zeros(frames, p, dtype=torch.float64),
    )
    # the dense Jacobian of all residuals in (θ, q_1, ..., q_m)
    dense = torch.zeros(frames * 6, p + frames * d, dtype=torch.float64)
    for f in range(frames):
        dense[6 * f : 6 * f + 6, :p] = j_t[f]
        dense[6 * f : 6 * f + 6, p + d * f : p + d * f + d] = j_q[f]
    step = torch.linalg.lstsq(dense, -r.reshape(-1, 1)).solution
    best = float((r.reshape(-1, 1) + dense @ step).square().sum())
    zero_q, zero_t = torch.zeros(d, d, dtype=torch.float64), torch.zeros(p, p, dtype=torch.float64)
    decrement = newton_decrement(normal, zero_q, zero_t)
    assert decrement > 0.0
    assert abs(decrement - (float(r.square().sum()) - best)) < 1e-10


@pytest.mark.slow
def test_the_3_hinge_knee_reaches_its_floor_where_small_damped_steps_had_stopped_it():
    """The accuracy benchmark's 3-hinge knee, seed 0 (5000 frames, 0.5 mm / 0.2°).

    In its flat valley the damped steps each gain little while the minimum is still standard
    errors away: the former stop on three such steps left the internal-external axis at 5.7×
    its floor. The stop on the undamped step's predicted gain reaches the floor.
    """
    path = REPO / "models" / "knee_3dof.xml"
    true = kinid.load_robot(path)
    recording, truth, q = kinid.simulate(
        true,
        5000,
        noise_mm=0.5,
        noise_deg=0.2,
        seed=0,
        track=["femur", "tibia"],
        dropout=0.02,
        tracker_offsets=True,
    )
    run = identify(perturb(true, 10.0, 5.0, seed=0), recording, IdentifyConfig())
    floor = noise_floor(kinid.load_robot(path), recording, truth, q)
    found = compare_joints(run.report, truth)
    best = compare_joints({"joints": floor.joints}, truth)
    for name, side in (("knee_flexion", "parent"), ("knee_rotation", "child")):
        for error in ("axis_deg", "line_mm"):
            assert found[name][side][error] < 1.5 * best[name][side][error], (name, side, error)


def test_the_convergence_test_survives_a_frame_block_singular_at_working_precision():
    """A frame block of rank one at a scale where an absolute 1e-12 ridge is lost in rounding."""
    from kinid.identify.refinement.arrow import Normal, newton_decrement

    d, p, m = 3, 2, 2
    u = torch.zeros(m, d, d, dtype=torch.float64)
    u[0] = torch.eye(d, dtype=torch.float64)
    seen = torch.tensor([2.0**20, 2.0**8, 0.0], dtype=torch.float64)
    u[1] = torch.outer(seen, seen)  # rank one; 1e-12 is lost beside its 2^16, an exact 0 pivot
    normal = Normal(
        u=u,
        w=torch.ones(m, p, d, dtype=torch.float64),
        v=10.0 * torch.eye(p, dtype=torch.float64),
        g_q=torch.ones(m, d, dtype=torch.float64),
        g_t=torch.ones(p, dtype=torch.float64),
        scores=torch.zeros(m, p, dtype=torch.float64),
    )
    eye_q = 1e-12 * torch.eye(d, dtype=torch.float64)
    eye_t = 1e-9 * torch.eye(p, dtype=torch.float64)
    assert math.isfinite(newton_decrement(normal, eye_q, eye_t))


def test_the_covariance_survives_a_frame_block_singular_at_working_precision():
    from kinid.identify.refinement.arrow import Normal, uncertainty

    seen = torch.tensor([2.0**20, 2.0**8, 0.0], dtype=torch.float64)
    u = torch.stack([torch.eye(3, dtype=torch.float64), torch.outer(seen, seen)])
    normal = Normal(
        u=u,
        w=torch.ones(2, 2, 3, dtype=torch.float64),
        v=10.0 * torch.eye(2, dtype=torch.float64),
        g_q=torch.ones(2, 3, dtype=torch.float64),
        g_t=torch.ones(2, dtype=torch.float64),
        scores=torch.ones(2, 2, dtype=torch.float64),
    )
    covariance, _ = uncertainty(normal)
    assert torch.isfinite(covariance).all()
