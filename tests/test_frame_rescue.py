"""Frames rejected because their angles are lost are taken back; wrong poses stay out."""

from __future__ import annotations

import math

import torch

import kinid
from kinid.identify.chain import REGISTRATION, TrackedChain
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.metrics import pose_residual
from kinid.identify.refinement.frame_rescue import rescue_frames
from kinid.identify.refinement.refine import RefineSettings, refine
from kinid.identify.refinement.residual_weights import robust_weights
from kinid.model.kinematic_model import BODY_TRANSFORMS

from .conftest import REPO

LOST = slice(100, 120)


def _at_truth(model_file="knee_1dof.urdf", chain_type=TrackedChain, static_root=False, **sim):
    """A true model's chain, its geometry, its recording's training batch and the true angles."""
    model = kinid.load_robot(REPO / "models" / model_file)
    recording, _, q = kinid.simulate(model, 600, noise_mm=0.5, noise_deg=0.2, seed=4, **sim)
    chain = chain_type(model, recording.bodies, static_root=static_root)
    dataset = PoseDataset(recording, chain, 0.1)
    batch = dataset.batch(dataset.train_frames)
    q_true = torch.as_tensor(q[dataset.train_frames], dtype=torch.float64)
    groups = [g for g in model.parameter_groups() if g != BODY_TRANSFORMS]
    return chain, chain.geometry_parameters((*groups, REGISTRATION)), batch, q_true


def _residual_and_weights(chain, batch, q):
    settings = RefineSettings()
    with torch.no_grad():
        pred = chain(q, batch.anchor, batch.readings)
    r = pose_residual(pred, batch.world, batch.mask, settings.pos_scale, settings.rot_scale)
    return r, robust_weights(r, batch.mask, settings.huber, settings.reject)


def test_a_stretch_of_lost_angles_is_restarted_from_its_neighbours():
    chain, _, batch, q_true = _at_truth()
    q = q_true.clone()
    q[LOST] += 2.5  # the tibia half a turn away: every pair of the stretch is rejected
    r, weights = _residual_and_weights(chain, batch, q)
    assert bool((weights[LOST, 1] == 0).all())
    settings = RefineSettings()
    rescued, count = rescue_frames(
        chain, batch, q, r, weights, settings.pos_scale, settings.rot_scale
    )
    assert count == LOST.stop - LOST.start
    assert float((rescued[LOST] - q_true[LOST]).abs().max()) < 0.03  # noise level (was 2.5)
    assert torch.equal(rescued[: LOST.start], q[: LOST.start])  # fitting frames untouched


def test_a_wrong_pose_is_not_taken_back():
    chain, _, batch, q_true = _at_truth()
    batch.world[LOST, 1, :, 3] += 0.2  # the tibia's cluster 20 cm off: wrong poses, right angles
    r, weights = _residual_and_weights(chain, batch, q_true)
    assert bool((weights[LOST, 1] == 0).all())
    settings = RefineSettings()
    rescued, count = rescue_frames(
        chain, batch, q_true, r, weights, settings.pos_scale, settings.rot_scale
    )
    assert count == 0 and torch.equal(rescued, q_true)


def test_the_refinement_takes_lost_frames_back_into_the_fit():
    chain, params, batch, q_true = _at_truth()
    q = q_true.clone()
    q[LOST] += 2.5
    angles, outcome = refine(chain, params, batch, q)
    assert outcome.rescued_frames >= LOST.stop - LOST.start
    assert bool((outcome.weights[LOST, 1] > 0).all())  # back in the fit
    assert float((angles[LOST] - q_true[LOST]).abs().max()) < 0.03
    assert outcome.converged


def test_a_frame_with_only_the_anchor_measured_is_no_start():
    chain, _, batch, q_true = _at_truth()
    tibia = chain.bodies.index("tibia")
    q = q_true.clone()
    q[LOST] += 2.5
    for gap in (slice(LOST.start - 5, LOST.start), slice(LOST.stop, LOST.stop + 5)):
        batch.mask[gap, tibia] = False  # the tibia missing: any angles fit these frames
        q[gap] = q_true[gap] + math.pi  # the antipode: no descent from there
    r, weights = _residual_and_weights(chain, batch, q)
    settings = RefineSettings()
    rescued, count = rescue_frames(
        chain, batch, q, r, weights, settings.pos_scale, settings.rot_scale
    )
    assert count == LOST.stop - LOST.start
    assert float((rescued[LOST] - q_true[LOST]).abs().max()) < 0.03


class _ChainWithoutReadings(TrackedChain):
    """A chain whose forward takes no readings (as third-party chains may)."""

    def forward(self, q, anchor_pose=None):
        return super().forward(q, anchor_pose)


def test_a_chain_that_takes_no_readings_is_refined_with_rejected_pairs():
    chain, params, batch, q_true = _at_truth(chain_type=_ChainWithoutReadings)
    batch.world[LOST, 1, :, 3] += 0.2  # wrong poses: rejected, and the rescue tries them
    _, outcome = refine(chain, params, batch, q_true)
    assert outcome.converged and outcome.rescued_frames == 0


def test_a_frame_with_a_wrong_pose_is_not_taken_back_by_fitting_it_unweighted():
    """One pose 30 mm off (rejected) beside one 5 mm off (down-weighted): IK on all of them
    would fit better unweighted, but the wrong pose still would not fit, so the frame stays."""
    chain, params, batch, q_true = _at_truth("finger_4dof.urdf")
    batch.world[LOST, chain.bodies.index("proximal"), 0, 3] += 0.03
    batch.world[LOST, chain.bodies.index("middle"), 1, 3] += 0.005
    _, outcome = refine(chain, params, batch, q_true)
    assert outcome.rescued_frames == 0 and outcome.converged
    assert bool((outcome.weights[LOST, chain.bodies.index("proximal")] == 0).all())


def test_a_frame_measuring_only_a_static_base_is_no_start():
    chain, _, batch, q_true = _at_truth(  # registered: the static base is no anchor
        "arm_6dof.urdf", static_root=True, track=["base_link", "link6"], root_motion=False
    )
    q_lost = q_true.clone()
    q_lost[LOST, 0] += 2.5
    flange = chain.bodies.index("link6")
    for gap in (slice(LOST.start - 5, LOST.start), slice(LOST.stop, LOST.stop + 5)):
        batch.mask[gap, flange] = False  # only the base: any angles fit these frames
        q_lost[gap] = q_true[gap] + math.pi
    settings = RefineSettings()
    r, _ = _residual_and_weights(chain, batch, q_lost)
    weights = robust_weights(r, batch.mask, settings.huber, settings.reject, per_body=True)
    rescued, count = rescue_frames(
        chain, batch, q_lost, r, weights, settings.pos_scale, settings.rot_scale
    )
    assert count == LOST.stop - LOST.start
    turned = torch.remainder(rescued[LOST] - q_true[LOST] + math.pi, 2 * math.pi) - math.pi
    assert float(turned.abs().max()) < 0.05  # the right branch, not just a fitting flange
