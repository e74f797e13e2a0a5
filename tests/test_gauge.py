"""Canonical gauges: the same data give one model, whatever gauge a run ends in."""

from __future__ import annotations

import copy
import math

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import kinid
from kinid.geometry import np_axis_angle_quat, np_matrix_to_quat, np_quat_to_matrix
from kinid.identify.chain import TrackedChain
from kinid.identify.gauges.canonical import canonicalize, rotation_about_line, twist_angle

from .conftest import REPO

unit = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.2)


@settings(max_examples=60, deadline=None)
@given(unit, unit, st.floats(-3.1, 3.1), st.floats(-2.5, 2.5))
def test_twist_angle_recovers_the_twist_of_twist_times_swing(axis, other, tau, sigma):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    swing_axis = np.cross(axis, other)
    if np.linalg.norm(swing_axis) < 1e-3:  # other ∥ axis: any perpendicular will do
        swing_axis = np.cross(axis, np.eye(3)[int(np.argmin(np.abs(axis)))])
    swing_axis /= np.linalg.norm(swing_axis)
    twist = np_quat_to_matrix(np_axis_angle_quat(axis, tau))
    swing = np_quat_to_matrix(np_axis_angle_quat(swing_axis, sigma))
    assert math.isclose(twist_angle(twist @ swing, axis), tau, abs_tol=1e-9)


def _knee_chain(seed: int = 0):
    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    chain = TrackedChain(model, ["femur", "tibia"])
    rng = np.random.default_rng(seed)
    index = {n: i for i, n in enumerate(model.frame_names)}
    with torch.no_grad():
        offset = model.frame_transforms[index[chain.trackers[1]]]
        offset.quat_raw.copy_(torch.as_tensor(np_matrix_to_quat(_random_rotation(rng, 0.4))))
        offset.pos.copy_(torch.as_tensor(rng.normal(scale=0.02, size=3)))
    return model, chain


def _random_rotation(rng, scale):
    vector = rng.normal(size=3)
    return np_quat_to_matrix(np_axis_angle_quat(vector, scale * np.linalg.norm(vector)))


def _apply_gauge(model, chain, slide: float, angle: float, flip: bool):
    """Move ``model`` along its gauges; returns the map ``q_model = a · q_before + b``."""
    joint = model.joint("knee_flexion")
    index = {n: i for i, n in enumerate(model.frame_names)}
    tracker = model.frame_transforms[index[chain.trackers[1]]]
    with torch.no_grad():
        joint.point.add_(slide * joint.axis)
        axis = joint.axis.numpy()
        point = joint.point.numpy()
        pos, quat = tracker.numpy()
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = np_quat_to_matrix(quat), pos
        moved = rotation_about_line(axis, point, angle) @ matrix
        tracker.quat_raw.copy_(torch.as_tensor(np_matrix_to_quat(moved[:3, :3])))
        tracker.pos.copy_(torch.as_tensor(moved[:3, 3]))
        if flip:
            joint.axis_raw.neg_()
    # pose = Rot(q)·T = Rot(q - angle)·Rot(angle)·T: the moved model needs q - angle
    return (-1.0, angle) if flip else (1.0, -angle)


def _predict(chain, q):
    anchor = torch.eye(4, dtype=torch.float64)[:3].expand(len(q), 3, 4)
    return chain(q, anchor)


def test_canonicalize_changes_no_prediction():
    model, chain = _knee_chain()
    start = copy.deepcopy(model)
    a, b = _apply_gauge(model, chain, slide=0.03, angle=0.7, flip=True)
    q = torch.linspace(0.0, 2.0, 50, dtype=torch.float64)[:, None]
    before = _predict(chain, a * q + b)
    fix = canonicalize(model, start, chain)
    after = _predict(chain, torch.as_tensor(fix.scale) * (a * q + b) + torch.as_tensor(fix.offset))
    assert torch.allclose(before, after, atol=1e-12)
    assert fix.flipped == ["knee_flexion"] and fix.changes_angles


def test_canonicalize_changes_no_prediction_of_any_segment_of_a_finger():
    """The angle gauge of a joint turns everything below it: lines and trackers further down."""
    model = kinid.load_robot(REPO / "models" / "finger_4dof.urdf")
    bodies = ["metacarpal", "proximal", "middle", "distal"]
    chain = TrackedChain(model, bodies)
    rng = np.random.default_rng(2)
    index = {n: i for i, n in enumerate(model.frame_names)}
    start = copy.deepcopy(model)
    with torch.no_grad():
        for tracker in chain.trackers[1:]:
            offset = model.frame_transforms[index[tracker]]
            offset.quat_raw.copy_(torch.as_tensor(np_matrix_to_quat(_random_rotation(rng, 0.6))))
            offset.pos.copy_(torch.as_tensor(rng.normal(scale=0.02, size=3)))
    q = torch.as_tensor(rng.uniform(-0.5, 1.2, size=(40, model.n_dof)))
    before = _predict(chain, q)
    fix = canonicalize(model, start, chain)
    assert set(fix.angle_offset_deg) == {"mcp_flexion", "pip", "dip"}
    mapped = torch.as_tensor(fix.scale) * q + torch.as_tensor(fix.offset)
    assert torch.allclose(before, _predict(chain, mapped), atol=1e-12)
    again = canonicalize(model, start, chain)  # idempotent
    assert not again.changes_angles


def test_models_in_different_gauges_end_in_the_same_canonical_model():
    """Two runs that differ only by gauge (point slid, tracker twisted, axis sense) agree."""
    model, chain = _knee_chain(seed=4)
    start = copy.deepcopy(model)
    results = []
    for slide, angle, flip in [(0.0, 0.0, False), (0.05, 0.9, False), (-0.02, -1.3, True)]:
        moved, moved_chain = copy.deepcopy(model), None
        moved_chain = TrackedChain.__new__(TrackedChain)
        moved_chain.__dict__.update(chain.__dict__)
        moved_chain.model = moved
        a, b = _apply_gauge(moved, moved_chain, slide, angle, flip)
        fix = canonicalize(moved, start, moved_chain)
        # the coordinate of one physical configuration (q = 0.4 in the original gauge)
        q_final = fix.scale[0] * (a * 0.4 + b) + fix.offset[0]
        state = {k: v.detach().clone() for k, v in moved.state_dict().items()}
        results.append((state, q_final))
    reference, q_reference = results[0]
    for state, q_final in results[1:]:
        assert math.isclose(q_final, q_reference, abs_tol=1e-9)
        for key, value in reference.items():
            other = state[key]
            if "quat" in key:  # q and -q are one rotation
                other = other * torch.sign(other @ value)
            assert torch.allclose(value, other, atol=1e-9), key


def test_the_canonical_point_is_the_line_point_closest_to_the_joint_frame_origin():
    model, chain = _knee_chain()
    start = copy.deepcopy(model)
    _apply_gauge(model, chain, slide=0.04, angle=0.0, flip=False)
    fix = canonicalize(model, start, chain)
    joint = model.joint("knee_flexion")
    assert abs(float(joint.point.detach() @ joint.axis.detach())) < 1e-12
    assert math.isclose(fix.slid_mm["knee_flexion"], 40.0, rel_tol=1e-6, abs_tol=1e-6)


def test_a_fixed_tracker_keeps_its_angle():
    model, chain = _knee_chain()
    start = copy.deepcopy(model)
    index = {n: i for i, n in enumerate(model.frame_names)}
    for param in model.frame_transforms[index[chain.trackers[1]]].parameters():
        param.requires_grad_(False)
    _apply_gauge(model, chain, slide=0.0, angle=0.5, flip=False)
    fix = canonicalize(model, start, chain)
    assert not fix.changes_angles and fix.angle_offset_deg == {}


@settings(max_examples=40, deadline=None)
@given(unit, st.floats(0.0, 3.1))
def test_batched_rotation_vectors_agree_with_axis_angle_quaternions(axis, angle):
    from kinid.geometry import np_rotvec_to_matrix

    axis = np.asarray(axis) / np.linalg.norm(axis)
    expected = np_quat_to_matrix(np_axis_angle_quat(axis, angle))
    got = np_rotvec_to_matrix(np.stack([angle * axis, np.zeros(3)]))
    assert np.allclose(got[0], expected, atol=1e-12) and np.allclose(got[1], np.eye(3))
