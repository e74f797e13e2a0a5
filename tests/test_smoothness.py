"""Regularizers see time: windows of consecutive frames, their context, the ``smooth`` prior."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

import kinid
from kinid.identify.chain import TrackedChain
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.learning.encoder import Latent
from kinid.identify.learning.regularizer import Regularizer, RegularizerContext
from kinid.identify.learning.training import Trainer, TrainSettings, encode_frames
from kinid.identify.run import IdentifyConfig, identify
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.plugins.manager import regularizers
from kinid.recording.recording import Recording
from kinid.tools.simulate import simulate

from .conftest import REPO, tilted_knee

KNEE = REPO / "models" / "knee_1dof.urdf"
RATE = 30.0


@pytest.fixture(scope="module")
def knee():
    """300 frames at 30 Hz (10 s) with 2 mm / 2° noise: per-frame angles visibly noisy."""
    return simulate(kinid.load_robot(KNEE), 300, rate=RATE, noise_mm=2.0, noise_deg=2.0, seed=0)


def _copy(state: dict) -> dict:
    return {k: v.clone() for k, v in state.items()}


def _prepare(recording: Recording):
    """A ``direct``-encoder run prepared up to training (angles by IK on the start geometry)."""
    config = IdentifyConfig(
        encoder="direct",
        encoder_options={"ik_iterations": "10"},
        init="file",
        refine=False,
        warmup_epochs=0,
        train=TrainSettings(epochs=0),
    )
    run = identify(tilted_knee(3.0, shift_m=0.0), recording, config)
    return run, {"chain": _copy(run.chain.state_dict()), "enc": _copy(run.encoder.state_dict())}


@pytest.fixture(scope="module")
def prepared(knee):
    """The knee run prepared up to training, and its start state."""
    return _prepare(knee[0])


def _trainer(prepared, regularizer: Regularizer, seed=0, epochs=30, geometry_lr=1e-2, batch=32):
    """A trainer of the prepared run from its start state."""
    run, start = prepared
    run.chain.load_state_dict(start["chain"])
    run.encoder.load_state_dict(start["enc"])
    settings = TrainSettings(
        epochs=epochs,
        batch_size=batch,
        geometry_lr=geometry_lr,
        eval_every=epochs,
        restore_best=False,
    )
    generator = torch.Generator().manual_seed(seed)
    return Trainer(
        run.chain, run.encoder, regularizer, run.dataset, run.geometry, settings, generator
    )


def _trained(prepared, regularizer: Regularizer, **kwargs):
    """Encoded training-frame angles ``(n_train,)`` and the knee axis after training."""
    run, _ = prepared
    _trainer(prepared, regularizer, **kwargs).run()
    q, _ = encode_frames(run.encoder, run.chain, run.dataset, run.dataset.train_frames)
    tracked = dict(zip(run.chain.bodies, run.chain.trackers, strict=True))
    axis = joint_geometry(run.model, tracked)["knee_flexion"]["axis_in_parent"]
    return q[:, 0].numpy(), np.array(axis)


def _angle_rms_deg(q: np.ndarray, truth: np.ndarray) -> float:
    """RMS error of encoded angles against the true ones, up to the gauge (sign, zero)."""
    sign = np.sign(np.corrcoef(q, truth)[0, 1])
    error = sign * q - truth
    return math.degrees(float(np.sqrt(np.mean((error - error.mean()) ** 2))))


def _axis_error_deg(axis: np.ndarray, truth: dict) -> float:
    true_axis = np.array(truth["joints"]["knee_flexion"]["axis_in_parent"])
    return math.degrees(math.acos(min(1.0, abs(float(axis @ true_axis)))))


def test_smooth_lowers_the_angle_noise_without_biasing_the_axis(knee, prepared):
    _, truth, q_true = knee
    run, _ = prepared
    true_q = q_true[run.dataset.train_frames, 0]
    start = joint_geometry(tilted_knee(3.0, shift_m=0.0), {"femur": "femur", "tibia": "tibia"})
    assert _axis_error_deg(np.array(start["knee_flexion"]["axis_in_parent"]), truth) > 2.9
    q_ae, axis_ae = _trained(prepared, regularizers().get("ae")())
    q_smooth, axis_smooth = _trained(prepared, regularizers().get("smooth")(time_scale="0.05"))
    error_ae = _angle_rms_deg(q_ae, true_q)
    error_smooth = _angle_rms_deg(q_smooth, true_q)
    assert error_ae > 2.0  # the per-frame angles carry the measurement noise
    assert error_smooth < 0.6 * error_ae
    axis_ae_deg, axis_smooth_deg = (
        _axis_error_deg(axis_ae, truth),
        _axis_error_deg(axis_smooth, truth),
    )
    assert axis_smooth_deg < 2.0  # from 3° off
    assert axis_smooth_deg <= axis_ae_deg + 0.3


class _Recorder(Regularizer):
    """Keeps every context it is given; no penalty."""

    name = "recorder"
    batching = "windows"

    def __init__(self, weight=None, **options):
        super().__init__(weight, **options)
        self.contexts: list[RegularizerContext] = []

    def penalty(self, latent, context):
        self.contexts.append(context)
        return latent.mean.new_zeros(())


class _FrameRecorder(_Recorder):
    name = "frame-recorder"
    batching = "frames"


def test_the_trainer_hands_windows_frames_and_times_to_the_regularizer(knee, prepared):
    recording, _, _ = knee
    run, _ = prepared
    dataset = run.dataset
    recorder = _Recorder(window="8")
    _trainer(prepared, recorder, epochs=2, batch=32).run()
    position = {int(f): i for i, f in enumerate(dataset.train_order)}
    seen = []
    for context in recorder.contexts:
        frames = context.frames.numpy()
        assert context.windows.shape[1] == 8 and 1 <= len(context.windows) <= 4  # 32 // 8
        assert sorted(context.windows.flatten().tolist()) == list(range(len(frames)))
        np.testing.assert_array_equal(dataset.train_frames[context.index.numpy()], frames)
        np.testing.assert_array_equal(context.time.numpy(), recording.time[frames])
        assert context.time.dtype == torch.float64
        for row in context.windows:
            places = [position[int(f)] for f in frames[row.numpy()]]
            assert places == list(range(places[0], places[0] + 8))  # consecutive, in time order
        assert torch.equal(context.mask, dataset.mask[torch.as_tensor(frames)])
        torch.testing.assert_close(
            context.q_scale, torch.tensor([TrainSettings().rot_scale], dtype=torch.float64)
        )
        seen.extend(frames.tolist())
    full = sum(len(c.windows) == 4 for c in recorder.contexts)
    assert full >= len(recorder.contexts) - 2  # a smaller batch only at an epoch's end
    assert sum(len(c.windows) for c in recorder.contexts) >= 2 * len(dataset.train_frames) / 8
    assert set(seen) == set(dataset.train_frames.tolist())


def test_frame_batches_draw_one_permutation_per_epoch_as_before(prepared):
    run, _ = prepared
    recorder = _FrameRecorder()
    _trainer(prepared, recorder, seed=7, epochs=2, batch=64).run()
    generator = torch.Generator().manual_seed(7)
    expected = []
    for _ in range(2):
        frames = run.dataset.train_frames[
            torch.randperm(len(run.dataset.train_frames), generator=generator).numpy()
        ]
        expected.extend(frames[i : i + 64].tolist() for i in range(0, len(frames), 64))
    assert [c.frames.tolist() for c in recorder.contexts] == expected
    assert all(c.windows is None for c in recorder.contexts)


def test_window_order_is_deterministic_per_seed(prepared):
    def order(seed):
        recorder = _Recorder()
        _trainer(prepared, recorder, seed=seed, epochs=1).run()
        return [c.frames.tolist() for c in recorder.contexts]

    first = order(3)
    assert first == order(3) and first != order(4)
    smooth = regularizers().get("smooth")
    first, second = (_trained(prepared, smooth(), seed=5, epochs=1)[0] for _ in range(2))
    np.testing.assert_array_equal(first, second)


def test_windowed_training_resumes_bit_for_bit(prepared):
    run, _ = prepared
    smooth = regularizers().get("smooth")()
    trainer = _trainer(prepared, smooth, seed=2, epochs=2)
    saved = {}

    def checkpoint(state):
        if not saved:  # after the first epoch
            saved["loop"] = copy.deepcopy(state())
            saved["modules"] = copy.deepcopy(trainer.modules.state_dict())
            saved["generator"] = trainer.generator.get_state()

    trainer.run(checkpoint=checkpoint)
    final = run.encoder.q.detach().clone()
    resumed = _trainer(prepared, smooth, seed=0, epochs=2)
    resumed.modules.load_state_dict(saved["modules"])
    resumed.generator.set_state(saved["generator"])
    resumed.run(resume=saved["loop"])
    assert torch.equal(run.encoder.q.detach(), final)
    assert not torch.equal(final, prepared[1]["enc"]["q"])


@pytest.fixture(scope="module")
def gappy(knee):
    """The knee recording with frames 50-54 unusable (the tibia lost) and its dataset."""
    recording, _, _ = knee
    poses = {name: pose.copy() for name, pose in recording.poses.items()}
    poses["tibia"][50:55] = np.nan
    gapped = Recording(poses=poses, time=recording.time.copy())
    model = kinid.load_robot(KNEE)
    return PoseDataset(gapped, TrackedChain(model, gapped.bodies))


def test_windows_tile_the_training_frames_and_span_dropped_frames(gappy):
    dataset = gappy
    assert not set(range(50, 55)) & set(dataset.train_order.tolist())
    position = {int(f): i for i, f in enumerate(dataset.train_order)}
    generator = torch.Generator().manual_seed(0)
    across = []
    for _ in range(4):
        batches = dataset.train_windows(8, 20, generator)
        assert all(b.shape == (2, 8) for b in batches[:-1]) and batches[-1].shape[1] == 8
        windows = np.concatenate(batches)
        assert set(windows.ravel().tolist()) == set(dataset.train_frames.tolist())
        for row in windows:
            places = [position[int(f)] for f in row]
            assert places == list(range(places[0], places[0] + 8))
            across.extend(k for k in range(7) if row[k] == 49 and row[k + 1] == 55)
    assert across  # 49 and 55 are neighbours in a window: the gap shows in their times
    steps = np.diff(dataset.time.numpy()[[49, 55]])
    assert steps[0] == pytest.approx(6 / RATE)
    assert len(dataset.train_windows(10_000, 20, generator)[0][0]) == len(dataset.train_order)


def test_smooth_penalty_is_the_scaled_finite_difference():
    # q = c t² has the second difference 2c exactly, on any time grid
    time = torch.tensor([0.0, 0.01, 0.03, 0.04, 0.07, 0.08], dtype=torch.float64)
    c = torch.tensor([3.0, -1.0], dtype=torch.float64)
    q = c * time[:, None] ** 2
    mask = torch.ones(6, 3, dtype=torch.bool)  # 18 measured pairs
    windows = torch.tensor([[0, 1, 2], [3, 4, 5]])
    scale = torch.tensor([0.5, 2.0], dtype=torch.float64)
    context = RegularizerContext(mask=mask, time=time, windows=windows, q_scale=scale)
    tau = 0.05
    smooth = regularizers().get("smooth")(time_scale=str(tau))
    expected = 2 * float(((tau**2 * 2 * c / scale) ** 2).sum()) / 18  # one triple per window
    assert float(smooth.penalty(Latent(q), context)) == pytest.approx(expected, rel=1e-12)
    # first order: q = c t has the velocity c
    first = regularizers().get("smooth")(time_scale=str(tau), order="1")
    q = c * time[:, None]
    expected = 4 * float(((tau * c / scale) ** 2).sum()) / 18  # two steps per window
    assert float(first.penalty(Latent(q), context)) == pytest.approx(expected, rel=1e-12)
    assert smooth.weight == 1.0 and smooth.window == 16 and smooth.batching == "windows"


def test_smooth_penalty_leaves_out_gaps_and_does_not_depend_on_the_frame_rate():
    smooth = regularizers().get("smooth")(time_scale="0.05", max_gap="0.1")
    time = torch.tensor([0.0, 0.01, 0.02, 0.5, 0.51, 0.52], dtype=torch.float64)
    q = torch.tensor([[0.0], [0.01], [0.02], [5.0], [5.01], [5.02]], dtype=torch.float64)
    windows = torch.arange(6).view(1, 6)
    context = RegularizerContext(
        mask=torch.ones(6, 1, dtype=torch.bool), time=time, windows=windows
    )
    assert float(smooth.penalty(Latent(q), context)) == pytest.approx(0.0, abs=1e-20)
    jump = q.clone()
    jump[4] += 0.01  # a kink after the gap is seen
    assert float(smooth.penalty(Latent(jump), context)) > 0

    def sampled(rate: float) -> float:
        t = torch.arange(0.0, 2.0, 1.0 / rate, dtype=torch.float64)
        wave = torch.sin(2 * math.pi * 1.5 * t)[:, None]
        length = 20
        rows = len(t) // length * length
        ctx = RegularizerContext(
            mask=torch.ones(rows, 2, dtype=torch.bool),
            time=t[:rows],
            windows=torch.arange(rows).view(-1, length),
        )
        return float(smooth.penalty(Latent(wave[:rows]), ctx))

    assert sampled(100.0) == pytest.approx(sampled(400.0), rel=0.1)


@pytest.mark.parametrize("order", ["1", "2"])
def test_smooth_penalty_gradient_matches_finite_differences(order):
    generator = torch.Generator().manual_seed(0)
    q = torch.randn(12, 2, dtype=torch.float64, generator=generator, requires_grad=True)
    steps = 0.01 + 0.01 * torch.rand(12, dtype=torch.float64, generator=generator)
    steps[6] = 1.0  # a gap: left out
    time = torch.cumsum(steps, 0)
    context = RegularizerContext(
        mask=torch.ones(12, 2, dtype=torch.bool),
        time=time,
        windows=torch.randperm(12, generator=generator).view(2, 6),
        q_scale=torch.tensor([0.1, 0.02], dtype=torch.float64),
    )
    smooth = regularizers().get("smooth")(order=order)
    assert torch.autograd.gradcheck(lambda x: smooth.penalty(Latent(x), context), (q,))


def test_smooth_needs_time_stamps_and_windows(prepared):
    run, _ = prepared
    smooth = regularizers().get("smooth")()
    latent = Latent(torch.zeros(4, 1, dtype=torch.float64))
    with pytest.raises(ValueError, match="not made of windows"):
        smooth.penalty(
            latent,
            RegularizerContext(
                mask=torch.ones(4, 1, dtype=torch.bool), time=torch.zeros(4, dtype=torch.float64)
            ),
        )
    untimed = Recording(poses=run.recording.poses, time=None)
    dataset = PoseDataset(untimed, run.chain)
    with pytest.raises(kinid.ConfigError, match="needs the recording's time stamps"):
        Trainer(
            run.chain, run.encoder, smooth, dataset, [], TrainSettings(epochs=1), torch.Generator()
        )


def test_smooth_options_are_checked():
    smooth = regularizers().get("smooth")
    for bad in ({"bogus": "1"}, {"order": "3"}, {"time_scale": "-1"}, {"window": "1"}):
        with pytest.raises(kinid.ConfigError, match="regularizer 'smooth'"):
            smooth(**bad)
    with pytest.raises(
        kinid.ConfigError, match="valid options: max_gap, order, time_scale, window"
    ):
        smooth(bogus="1")
    assert smooth(window="32").window == 32
