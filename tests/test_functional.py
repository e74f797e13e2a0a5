"""Functional axis and pivot from relative segment motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kinid
from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix, np_rotvec_to_matrix
from kinid.identify.start.functional import (
    hinge_axis,
    pivot_point,
    relative_poses,
    rotation_between,
    sara_axis,
    score_centre,
)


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


# --- SCoRE and SARA on world poses of two segments ---------------------------------------------


HINGE_AXIS = np.array([0.1, 0.9, 0.2]) / np.linalg.norm([0.1, 0.9, 0.2])
CENTRE_A = np.array([0.01, -0.02, -0.4])  # joint centre in the parent frame
CENTRE_B = np.array([0.02, 0.005, 0.1])  # the same point in the child frame
REST = np_rotvec_to_matrix(np.array([[0.1, 0.2, 0.3]]))[0]  # child orientation at zero angle


def _two_segments(rel_rot, m, seed, noise_mm=0.0, noise_deg=0.0):
    """World poses of a moving parent and of a child turning by ``rel_rot`` about the centre."""
    rng = np.random.default_rng(seed)
    parent = np.tile(np.eye(4), (m, 1, 1))
    parent[:, :3, :3] = np_rotvec_to_matrix(rng.normal(0.0, 0.3, (m, 3)))
    parent[:, :3, 3] = rng.normal(0.0, 0.1, (m, 3))
    relative = np.tile(np.eye(4), (m, 1, 1))
    relative[:, :3, :3] = rel_rot @ REST
    relative[:, :3, 3] = CENTRE_A - relative[:, :3, :3] @ CENTRE_B
    child = parent @ relative
    for poses in (parent, child):
        poses[:, :3, 3] += rng.normal(0.0, 1e-3 * noise_mm, (m, 3))
        poses[:, :3, :3] = poses[:, :3, :3] @ np_rotvec_to_matrix(
            rng.normal(0.0, math.radians(noise_deg), (m, 3))
        )
    return parent, child


def _hinge(m=300, seed=0, span=1.6, **noise):
    angles = np.linspace(0.0, span, m)
    return _two_segments(np_rotvec_to_matrix(angles[:, None] * HINGE_AXIS), m, seed, **noise)


def _ball(m=300, seed=0, spread=0.5, **noise):
    rng = np.random.default_rng([seed, 7])
    return _two_segments(np_rotvec_to_matrix(rng.normal(0.0, spread, (m, 3))), m, seed, **noise)


def _axis_error_deg(found, true):
    return math.degrees(math.acos(min(1.0, abs(float(found @ true)))))


def _line_error_mm(point, axis, true_point):
    offset = true_point - point
    return 1e3 * float(np.linalg.norm(offset - (offset @ axis) * axis))


def test_score_recovers_an_exact_ball_joint_centre():
    result = score_centre(*_ball())
    np.testing.assert_allclose(result.centre_in_parent, CENTRE_A, atol=1e-9)
    np.testing.assert_allclose(result.centre_in_child, CENTRE_B, atol=1e-9)
    assert result.rms_mm < 1e-9 and result.frames == 300


def test_sara_recovers_an_exact_hinge_axis():
    parent, child = _hinge()
    result = sara_axis(parent, child)
    sense = np.sign(result.axis_in_parent @ HINGE_AXIS)
    np.testing.assert_allclose(sense * result.axis_in_parent, HINGE_AXIS, atol=1e-9)
    np.testing.assert_allclose(sense * result.axis_in_child, REST.T @ HINGE_AXIS, atol=1e-9)
    # same sense in both frames: the child axis maps onto the parent axis at every frame
    relative = relative_poses(parent, child)
    for frame in (0, 150, 299):
        np.testing.assert_allclose(
            relative[frame, :3, :3] @ result.axis_in_child, result.axis_in_parent, atol=1e-9
        )
    assert _line_error_mm(result.point_in_parent, result.axis_in_parent, CENTRE_A) < 1e-6
    assert _line_error_mm(result.point_in_child, result.axis_in_child, CENTRE_B) < 1e-6
    # the reported point is the axis point closest to the child frame's origin
    assert abs(float(result.point_in_child @ result.axis_in_child)) < 1e-9
    np.testing.assert_allclose(
        relative[42, :3, :3] @ result.point_in_child + relative[42, :3, 3],
        result.point_in_parent,
        atol=1e-9,
    )
    assert result.rms_mm < 1e-9 and result.hinge_ratio < 1e-9


def test_sara_on_a_ball_joint_says_it_is_no_hinge():
    result = sara_axis(*_ball())
    assert result.hinge_ratio > 0.3


def test_score_refuses_a_hinge_and_both_refuse_too_little_motion():
    with pytest.raises(kinid.DataError, match="single axis.*sara_axis"):
        score_centre(*_hinge())
    tiny = _hinge(span=math.radians(2.0))
    with pytest.raises(kinid.DataError, match="SCoRE: less than about 5°"):
        score_centre(*tiny)
    with pytest.raises(kinid.DataError, match="SARA: less than about 5°"):
        sara_axis(*tiny)
    still = _ball(spread=math.radians(0.3))
    with pytest.raises(kinid.DataError, match="less than about 5°"):
        score_centre(*still)


def test_missing_frames_are_skipped_and_too_few_refused():
    parent, child = _ball(m=60, noise_mm=0.3, noise_deg=0.1)
    full = score_centre(parent[20:], child[20:])
    parent[:10, 0, 3] = np.nan
    child[10:20, 1, 1] = np.nan
    gappy = score_centre(parent, child)
    assert gappy.frames == 40
    np.testing.assert_allclose(gappy.centre_in_parent, full.centre_in_parent, atol=1e-12)
    hinge_parent, hinge_child = _hinge(m=60)
    hinge_parent[5:] = np.nan
    for method, name in ((score_centre, "SCoRE"), (sara_axis, "SARA")):
        with pytest.raises(kinid.DataError, match=f"{name} needs at least 10 frames.*got 5"):
            method(hinge_parent, hinge_child)
    with pytest.raises(kinid.DataError, match="60 parent but 59 child"):
        sara_axis(parent, child[1:])
    with pytest.raises(kinid.DataError, match=r"child poses must be \(frames, 4, 4\)"):
        score_centre(parent, child[:, :3])


N_REPEATS = 20


def test_sara_with_noise_is_unbiased_and_converges_with_more_frames():
    """Noisy hinge (0.5 mm, 0.2° per segment): errors shrink like 1/√frames, no bias."""
    errors = {}
    for m in (200, 800):
        axes, axis_errors, line_errors = [], [], []
        for seed in range(N_REPEATS):
            result = sara_axis(*_hinge(m=m, seed=seed, noise_mm=0.5, noise_deg=0.2))
            axis = result.axis_in_parent * np.sign(result.axis_in_parent @ HINGE_AXIS)
            axes.append(axis)
            axis_errors.append(_axis_error_deg(axis, HINGE_AXIS))
            line_errors.append(_line_error_mm(result.point_in_parent, axis, CENTRE_A))
        errors[m] = (
            np.sqrt(np.mean(np.square(axis_errors))),
            np.sqrt(np.mean(np.square(line_errors))),
        )
        axes = np.array(axes)
        standard_error = axes.std(axis=0, ddof=1) / math.sqrt(N_REPEATS)
        assert (np.abs(axes.mean(axis=0) - HINGE_AXIS) < 4 * standard_error + 1e-6).all()
        # the residual is at the level of the noise (two segments, lever arm of the rotation noise)
        assert 0.5 < result.rms_mm < 5.0
    assert errors[200][0] < 0.2 and errors[200][1] < 0.8
    for kind in (0, 1):  # four times the frames: about half the error
        assert 0.3 < errors[800][kind] / errors[200][kind] < 0.8


def test_score_with_noise_is_unbiased_and_converges_with_more_frames():
    rms = {}
    for m in (200, 800):
        centres = np.array(
            [
                score_centre(*_ball(m=m, seed=seed, noise_mm=0.5, noise_deg=0.2)).centre_in_parent
                for seed in range(N_REPEATS)
            ]
        )
        standard_error = centres.std(axis=0, ddof=1) / math.sqrt(N_REPEATS)
        assert (np.abs(centres.mean(axis=0) - CENTRE_A) < 4 * standard_error + 1e-9).all()
        rms[m] = 1e3 * float(np.sqrt(np.mean(np.sum((centres - CENTRE_A) ** 2, axis=1))))
    assert rms[200] < 0.8
    assert 0.3 < rms[800] / rms[200] < 0.8
