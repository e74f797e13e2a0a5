"""Time offsets between streamed joint readings and the instrument (``--time-offset``)."""

from __future__ import annotations

import importlib
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import kinid
from kinid.identify.chain import TrackedChain
from kinid.identify.config import IdentifyConfig
from kinid.identify.learning.dataset import EDGE_S, read_where_needed
from kinid.identify.readings import JointReadings
from kinid.identify.time_offsets import fold_step, moving_streams, time_streams
from kinid.recording.streams import JointStream, sample
from kinid.tools.calibration_sim import simulate_calibration
from kinid.tools.stream_sim import JOINT_TOPIC, simulate_moving_calibration
from kinid.tools.summary import summary_lines

identify = importlib.import_module("kinid.identify.run").identify

REPO = Path(__file__).resolve().parents[1]
ARM = REPO / "models" / "arm_6dof.urdf"


def test_a_stream_is_interpolated_with_its_rate_and_not_across_gaps_or_beyond_its_ends():
    times = np.array([0.0, 0.1, 0.2, 0.3, 1.0, 1.1, 1.2])
    stream = JointStream(times, 2.0 * times + 1.0, "/joint_states")
    values, rates = sample(stream, np.array([-0.05, 0.05, 0.25, 0.6, 1.15, 1.3]))
    np.testing.assert_allclose(values[[1, 2, 4]], [1.1, 1.5, 3.3])
    np.testing.assert_allclose(rates[[1, 2, 4]], [2.0, 2.0, 2.0])
    assert np.isnan(values[[0, 3, 5]]).all() and np.isnan(rates[[0, 3, 5]]).all()
    with pytest.raises(ValueError, match="increase"):
        JointStream(np.array([0.0, 0.0]), np.array([1.0, 2.0]), "s")


def test_the_rate_of_a_smooth_stream_is_its_derivative():
    times = np.arange(0.0, 2.0, 0.002)
    stream = JointStream(times, np.sin(3.0 * times), "s")
    at = np.linspace(0.1, 1.9, 50)
    values, rates = sample(stream, at)
    np.testing.assert_allclose(values, np.sin(3.0 * at), atol=5e-6)
    np.testing.assert_allclose(rates, 3.0 * np.cos(3.0 * at), atol=5e-5)


def _readings_with_streams() -> JointReadings:
    return JointReadings([0, 2], ["a", "c"], 3, streams=["/arm", "/head"])


def test_readings_move_by_offset_times_rate_per_stream_and_keep_the_rest():
    module = _readings_with_streams().double()
    with torch.no_grad():
        module.time_offset.copy_(torch.tensor([0.01, -0.02], dtype=torch.float64))
    q = torch.tensor([[9.0, 9.0, 9.0]], dtype=torch.float64)
    readings = torch.tensor([[1.0, float("nan"), 2.0]], dtype=torch.float64)
    rates = torch.tensor([[3.0, float("nan"), 5.0]], dtype=torch.float64)
    out = module(q, readings, rates)
    torch.testing.assert_close(out, torch.tensor([[1.03, 9.0, 1.9]], dtype=torch.float64))
    torch.testing.assert_close(module(q, readings), torch.tensor([[1.0, 9.0, 2.0]]).double())
    assert module.stream_of("c") == "/head" and module.time_offsets() == {
        "/arm": pytest.approx(0.01),
        "/head": pytest.approx(-0.02),
    }


def test_the_time_offset_gradient_matches_finite_differences():
    module = _readings_with_streams().double()
    readings = torch.tensor(np.random.default_rng(0).normal(size=(5, 3)))
    rates = torch.tensor(np.random.default_rng(1).normal(size=(5, 3)))
    q = torch.zeros(5, 3, dtype=torch.float64)

    def output(offset):
        with torch.no_grad():
            module.time_offset.copy_(offset)
        return module(q, readings, rates)

    offset = torch.tensor([0.003, -0.001], dtype=torch.float64, requires_grad=True)
    analytic = torch.autograd.functional.jacobian(
        lambda d: torch.func.functional_call(module, {"time_offset": d}, (q, readings, rates)),
        offset,
    )
    step = 1e-6
    for k in range(2):
        moved = offset.detach().clone()
        moved[k] += step
        numeric = (output(moved) - output(offset.detach())) / step
        torch.testing.assert_close(analytic[..., k], numeric, atol=1e-7, rtol=1e-6)


def test_auto_estimates_offsets_only_of_readings_that_move_smoothly():
    truth = kinid.load_robot(ARM)
    moving, _ = simulate_moving_calibration(truth, "flange", 4.0, tracker_hz=50, joint_hz=100)
    assert moving_streams(moving) == [JOINT_TOPIC]
    streams = time_streams(moving, "auto", list(moving.joints))
    assert streams == {name: JOINT_TOPIC for name in moving.joints}
    dwells, _ = simulate_calibration(truth, "flange", 100, seed=1)  # pose to pose, 1 s apart
    assert (
        moving_streams(dwells) == [] and time_streams(dwells, "auto", list(dwells.joints)) is None
    )
    assert time_streams(moving, "off", list(moving.joints)) is None
    at_frames = kinid.Recording.from_arrays(
        {}, moving.time, points=moving.points, joints=moving.joints
    )
    assert time_streams(at_frames, "auto", list(moving.joints)) is None  # the frames' clock
    assert set(time_streams(at_frames, "on", list(moving.joints)).values()) == {"frames"}
    untimed = kinid.Recording.from_arrays(dwells.poses, joints=dwells.joints)
    with pytest.raises(kinid.ConfigError, match="needs time stamps"):
        time_streams(untimed, "on", list(untimed.joints))


def _moving_arm(seed: int, offset_s: float):
    from kinid.tools.simulate import perturb

    truth = perturb(kinid.load_robot(ARM), 0.5, 2.0, seed=seed)
    return simulate_moving_calibration(
        truth, "flange", 10.0, tracker_hz=100, joint_hz=250, time_offset_s=offset_s, seed=seed
    )


@pytest.mark.slow
def test_a_moving_calibration_recovers_the_readings_time_offset_and_the_fit():
    """15 ms between a 100 Hz tracker and 250 Hz joint states: found, with its std."""
    recording, truth = _moving_arm(3, 0.015)
    run = identify(kinid.load_robot(ARM), recording, IdentifyConfig(refine_iterations=30))
    entry = run.report["time_offsets"][JOINT_TOPIC]
    error_ms = abs(entry["offset_ms"] - 15.0)
    assert 0 < entry["std_ms"] < 1.0 and error_ms < 4 * entry["std_ms"], entry
    assert run.report["metrics"]["val_pos_rmse_mm"] < 0.15  # 0.05 mm per axis: 0.087 in 3D
    assert run.chain.readings.time_offset.abs().max() < 1e-9  # folded into the sampling
    lines = summary_lines(run.report, 1.0, Path("r"), [])
    assert any(line.startswith("time offset of the joint readings") for line in lines)


@pytest.mark.slow
def test_without_the_offset_a_moving_calibration_misses_by_millimetres():
    recording, _ = _moving_arm(3, 0.015)
    config = IdentifyConfig(refine_iterations=30, time_offset="off")
    run = identify(kinid.load_robot(ARM), recording, config)
    assert run.report["time_offsets"] is None
    assert run.report["metrics"]["val_pos_rmse_mm"] > 1.0


def test_an_offset_beyond_the_bound_is_one_line_naming_the_stream():
    readings = _readings_with_streams().double()
    with torch.no_grad():
        readings.time_offset.copy_(torch.tensor([0.2, 0.7], dtype=torch.float64))
    resampled = []
    run = SimpleNamespace(
        chain=SimpleNamespace(readings=readings),
        dataset=SimpleNamespace(resample_readings=resampled.append),
    )
    with pytest.raises(kinid.ConfigError, match=r"/head \+700\.0 ms\) are beyond ±500 ms"):
        fold_step(run)
    assert not resampled and readings.time_base.tolist() == [0.0, 0.0]
    with torch.no_grad():
        readings.time_offset.copy_(torch.tensor([0.2, -0.1], dtype=torch.float64))
    assert fold_step(run) == pytest.approx(0.2) and len(resampled) == 1
    assert readings.time_base.tolist() == pytest.approx([0.2, -0.1])
    assert readings.time_offset.abs().max() == 0.0


@pytest.mark.slow
def test_the_estimated_offset_std_is_consistent_over_recordings():
    """Over independent recordings the errors are of the size of the reported std."""
    z = []
    for seed in (5, 6):
        recording, _ = _moving_arm(seed, 0.02)
        run = identify(kinid.load_robot(ARM), recording, IdentifyConfig(refine_iterations=30))
        entry = run.report["time_offsets"][JOINT_TOPIC]
        z.append((entry["offset_ms"] - 20.0) / entry["std_ms"])
    assert all(math.isfinite(v) and abs(v) < 4 for v in z), z


def test_auto_judges_only_the_models_coordinates_not_a_reading_left_out():
    """A still arm beside a conveyor that moves smoothly on the same JointState topic."""
    times = np.arange(0.0, 4.0, 0.01)
    streams = {
        "joint1": JointStream(times, np.full(times.shape, 0.3), JOINT_TOPIC),
        "conveyor": JointStream(times, np.sin(times), JOINT_TOPIC),
    }
    joints = {name: sample(stream, times)[0] for name, stream in streams.items()}
    points = {"flange": np.zeros((times.size, 3))}
    recording = kinid.Recording.from_arrays(
        {}, times, points=points, joints=joints, joint_streams=streams
    )
    assert moving_streams(recording) == [JOINT_TOPIC]  # the conveyor moves
    assert moving_streams(recording, ["joint1"]) == []
    assert time_streams(recording, "auto", ["joint1"]) is None


@pytest.mark.slow
def test_a_calibration_leaves_out_frames_without_readings_and_near_the_streams_ends():
    """A tracker sample before the first joint state no longer makes the autoencoder run."""
    recording, _ = simulate_calibration(kinid.load_robot(ARM), "flange", 120, seed=4)
    joints = {name: values.copy() for name, values in recording.joints.items()}
    for values in joints.values():
        values[:2] = np.nan  # the first two frames come before the robot's first reading
    early = kinid.Recording.from_arrays(recording.poses, recording.time, joints=joints)
    run = identify(kinid.load_robot(ARM), early, IdentifyConfig(refine_iterations=20))
    assert run.outcome.stop_reason == "every coordinate measured"
    assert not run.dataset.usable[:2].any() and run.dataset.usable[2:].all()
    moving, _ = _moving_arm(3, 0.015)
    chain = TrackedChain(
        kinid.load_robot(ARM),
        moving.bodies,
        points=list(moving.points),
        readings=list(moving.joints),
        time_streams={name: JOINT_TOPIC for name in moving.joints},
    )
    keep = read_where_needed(moving, chain)
    stream = moving.joint_streams["joint1"]
    near_ends = (moving.time < stream.times[0] + EDGE_S) | (moving.time > stream.times[-1] - EDGE_S)
    assert near_ends[:12].all() and near_ends[-8:].all() and near_ends.sum() == 20  # 100 Hz
    assert not keep[near_ends].any() and keep[~near_ends].all()
