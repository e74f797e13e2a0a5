"""Functional axis and pivot from relative segment motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinid
from kinid.functional import hinge_axis, pivot_point, relative_poses, rotation_between
from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix


def _hinge_motion(axis, pivot_a, pivot_b, angles, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    axis = axis / np.linalg.norm(axis)
    out = np.tile(np.eye(4), (len(angles), 1, 1))
    for i, angle in enumerate(angles):
        rot = np_quat_to_matrix(np_axis_angle_quat(axis, angle))
        out[i, :3, :3] = rot
        out[i, :3, 3] = pivot_a - rot @ pivot_b + rng.normal(0, noise, 3)
    return out


def test_axis_and_pivot_of_an_exact_hinge():
    axis = np.array([0.1, 0.9, 0.2])
    rel = _hinge_motion(
        axis, np.array([0.0, 0.0, -0.4]), np.array([0.02, 0.0, 0.1]), np.linspace(0, 1.8, 200)
    )
    found, in_b, planarity = hinge_axis(rel)
    assert abs(abs(found @ axis / np.linalg.norm(axis)) - 1) < 1e-12 and planarity > 0.999999
    c_a, c_b, rms = pivot_point(rel)
    assert rms < 1e-9
    # every returned point lies on the axis line in A
    d = c_a - np.array([0.0, 0.0, -0.4])
    assert np.linalg.norm(d - (d @ found) * found) < 1e-9
    assert np.allclose(rel[100, :3, :3] @ c_b + rel[100, :3, 3], c_a, atol=1e-9)


def test_too_little_motion_is_refused():
    rel = _hinge_motion(np.array([0, 1.0, 0]), np.zeros(3), np.zeros(3), np.linspace(0, 0.01, 50))
    with pytest.raises(kinid.DataError, match="relative rotation"):
        hinge_axis(rel)
    with pytest.raises(kinid.DataError, match="at least 10 frames"):
        hinge_axis(rel[:5])


def test_relative_poses_and_missing_rows():
    a = np.tile(np.eye(4), (3, 1, 1))
    a[:, 0, 3] = [1.0, 2.0, np.nan]
    b = np.tile(np.eye(4), (3, 1, 1))
    rel = relative_poses(a, b)
    assert rel[0, 0, 3] == -1.0 and np.isnan(rel[2]).any()


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1),
)
def test_rotation_between_maps_a_to_b(a, b):
    a, b = np.asarray(a), np.asarray(b)
    rot = rotation_between(a, b)
    assert np.allclose(rot @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-9)
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) and math.isclose(np.linalg.det(rot), 1)
    assert np.allclose(rotation_between(a, -a) @ a, -a, atol=1e-9)
