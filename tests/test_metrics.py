"""Pose residuals and reported metrics: known values, masks, finite-difference gradients."""

from __future__ import annotations

import math

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix
from kinid.identify.metrics import matrix_residual, pose_errors, pose_residual


def _pose(rot: np.ndarray, trans) -> torch.Tensor:
    return torch.tensor(np.concatenate([rot, np.asarray(trans, float)[:, None]], axis=1))


def _rot(axis, degrees):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np_quat_to_matrix(np_axis_angle_quat(axis, math.radians(degrees)))


def test_errors_of_known_offsets():
    target = torch.stack([_pose(np.eye(3), [0, 0, 0])] * 4).view(2, 2, 3, 4)
    pred = target.clone()
    pred[0, 1, :, 3] += torch.tensor([0.003, 0.0, 0.004], dtype=torch.float64)  # 5 mm
    pred[1, 1] = _pose(_rot([1, 2, 3], 2.0), [0, 0, 0])  # 2 degrees
    mask = torch.tensor([[True, True], [True, True]])
    errors = pose_errors(pred, target, mask)
    assert errors["pairs"] == 4 and errors["frames"] == 2
    assert math.isclose(errors["pos_rmse_mm"], math.sqrt(25 / 4), rel_tol=1e-12)
    assert math.isclose(errors["rot_rmse_deg"], math.sqrt(4 / 4), rel_tol=1e-9)
    squared = 0.003**2 + 0.004**2 + float(((pred[1, 1] - target[1, 1]) ** 2).sum())
    assert math.isclose(errors["mse"], squared / (16 * 4), rel_tol=1e-12)


def test_masked_pairs_do_not_count():
    target = torch.zeros(3, 2, 3, 4, dtype=torch.float64)
    target[..., :3] = torch.eye(3, dtype=torch.float64)
    pred = target.clone()
    pred[:, 1, 0, 3] = 1.0  # a 1 m error on body 1 ...
    mask = torch.tensor([[True, False]] * 3)  # ... that was never measured
    errors = pose_errors(pred, target, mask)
    assert errors["mse"] == 0.0 and errors["pos_rmse_mm"] == 0.0 and errors["pairs"] == 3
    assert torch.all(pose_residual(pred, target, mask) == 0)
    empty = pose_errors(pred, target, torch.zeros(3, 2, dtype=torch.bool))
    assert empty["pairs"] == 0 and math.isnan(empty["mse"])


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1),
    st.floats(0.0, 170.0),
    st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),
)
def test_rotation_angle_and_scaled_norm(axis, degrees, offset):
    target = _pose(np.eye(3), [0.0, 0.0, 0.0]).view(1, 1, 3, 4)
    pred = _pose(_rot(axis, degrees), offset).view(1, 1, 3, 4)
    mask = torch.ones(1, 1, dtype=torch.bool)
    errors = pose_errors(pred, target, mask)
    assert math.isclose(errors["rot_rmse_deg"], degrees, abs_tol=1e-6)
    residual = pose_residual(pred, target, mask, pos_scale=0.002, rot_scale=0.01)
    angle = math.radians(degrees)
    # ‖ΔR‖²_F = 4 (1 - cos θ)
    expected = float(np.sum(np.square(offset))) / 0.002**2 + 4 * (1 - math.cos(angle)) / (
        2 * 0.01**2
    )
    assert math.isclose(float(residual.square().sum()), expected, rel_tol=1e-9, abs_tol=1e-9)
    assert torch.equal(matrix_residual(pred, target, mask), (pred - target).flatten(-2))


def test_residual_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    target = torch.tensor(rng.normal(size=(4, 2, 3, 4)))
    pred = torch.tensor(rng.normal(size=(4, 2, 3, 4)), requires_grad=True)
    mask = torch.tensor([[True, False], [True, True], [False, True], [True, True]])
    assert torch.autograd.gradcheck(lambda p: pose_residual(p, target, mask), (pred,))
