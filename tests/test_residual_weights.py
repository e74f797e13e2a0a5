"""The refinement's robust weights, and which frames they can judge."""

from __future__ import annotations

import torch

import kinid
from kinid.identify.chain import TrackedChain
from kinid.identify.dataset import PoseDataset
from kinid.identify.residual_weights import frame_redundancy, robust_weights

from .conftest import REPO


def _batch(model_file: str, track: list[str], frames: int = 200):
    model = kinid.load_robot(REPO / "models" / model_file)
    recording, _, _ = kinid.simulate(model, frames, seed=1, track=track, dropout=0.1)
    chain = TrackedChain(model, recording.bodies)
    dataset = PoseDataset(recording, chain, 0.1)
    return chain, dataset.batch(dataset.train_frames)


def test_a_frame_its_own_angles_fit_exactly_has_no_redundancy():
    chain, batch = _batch("arm_6dof.urdf", ["base_link", "flange"])
    redundancy = frame_redundancy(chain, batch)
    flange = batch.mask[:, chain.bodies.index("flange")]
    assert bool((redundancy[flange] == 0).all())  # 6 numbers, 6 angles
    assert bool((redundancy[~flange] == -6).all())  # the anchor alone measures nothing
    chain, batch = _batch("knee_3dof.xml", ["femur", "tibia"])
    tibia = batch.mask[:, chain.bodies.index("tibia")]
    assert bool((frame_redundancy(chain, batch)[tibia] == 3).all())  # 6 numbers, 3 angles


def test_frames_without_redundancy_are_never_outliers():
    chain, batch = _batch("arm_6dof.urdf", ["base_link", "flange"])
    generator = torch.Generator().manual_seed(0)
    residual = 1e-6 * (1.0 + torch.rand(*batch.mask.shape, 6, generator=generator))
    residual = residual.to(torch.float64)
    residual[::7] *= 100.0  # unfinished solves, not wrong poses
    judged = frame_redundancy(chain, batch) > 0
    weights = robust_weights(residual, batch.mask, 3.0, 10.0, judged=judged)
    assert torch.equal(weights, batch.mask.to(weights.dtype))
    unjudged = robust_weights(residual, batch.mask, 3.0, 10.0)
    assert bool((unjudged[batch.mask] == 0).any())  # what judging them would have done
