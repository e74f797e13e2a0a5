"""The root segment's pose refined with the angles: its batch, its chain, its Jacobian."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest
import torch

import kinid
from kinid.geometry import so3_exp
from kinid.identify.chain import TrackedChain
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.markers import bind_markers
from kinid.identify.metrics import pose_residual
from kinid.identify.refinement.geometry_jacobian import residual_jacobians
from kinid.identify.refinement.root_pose import (
    ROOT_COLUMNS,
    FrameUnknowns,
    RootMarkers,
    RootPoseChain,
    root_correction,
)

from .conftest import KNEE, REPO

sys.path.insert(0, str(REPO / "benchmarks"))
bench = importlib.import_module("bench_markers")
POS_SCALE, ROT_SCALE = 1e-3, 0.01


@pytest.fixture(scope="module")
def knee():
    """A marker-only knee: its chain, its frame unknowns and a batch of 6 frames."""
    model = kinid.load_robot(KNEE)
    recording, _ = bench.simulate_markers(model, ["femur", "tibia"], 60, seed=1)
    bound = bind_markers(model, recording)
    chain = TrackedChain(model, bound.bodies, points=list(bound.points))
    dataset = PoseDataset(bound, chain, val_fraction=0.0)
    unknowns = FrameUnknowns(chain, RootMarkers.of(bound, chain.anchor_name))
    return chain, unknowns, dataset.batch(dataset.train_frames[:6])


def test_the_correction_is_a_rotation_that_starts_as_the_exponential_map():
    xi = torch.tensor(np.random.default_rng(0).normal(scale=0.3, size=(5, 6)))
    pose = root_correction(xi)
    rot = pose[..., :3]
    eye = torch.eye(3, dtype=rot.dtype).expand_as(rot)
    torch.testing.assert_close(rot @ rot.transpose(1, 2), eye)
    torch.testing.assert_close(pose[..., 3], xi[:, 3:])
    small = 1e-4 * xi[:, :3]  # equal to first order: the same tangent at the identity
    delta = root_correction(torch.cat([small, xi[:, 3:]], 1))[..., :3] - so3_exp(small)
    assert float(delta.abs().max()) < 1e-10
    torch.testing.assert_close(root_correction(xi * 0.0)[..., :3], eye)


def test_the_root_markers_join_the_batch_and_the_anchor_pair_leaves_it(knee):
    chain, unknowns, batch = knee
    markers, n = unknowns.markers, len(chain.bodies)
    extended = unknowns.batch(batch)
    assert extended.world.shape[1] == n + len(markers.names) == len(unknowns.chain.bodies)
    assert not extended.mask[:, chain.anchor].any()
    assert torch.equal(extended.mask[:, n:], torch.isfinite(_track(markers, batch)).all(-1))
    q = chain.model.qpos0().expand(len(batch), -1)
    with torch.no_grad():
        pred = unknowns.chain(unknowns.unknowns(q), extended.anchor)
        plain = chain(q, batch.anchor)
    assert torch.equal(pred[:, :n], plain)  # no correction: the chain as it was
    # the root's markers at the rigid fit: its residual, well under a millimetre per axis
    error = (pred[:, n:, :, 3] - extended.world[:, n:, :, 3])[extended.mask[:, n:]]
    assert 0.0 < float(error.abs().max()) < 2e-3


def _track(markers: RootMarkers, batch) -> torch.Tensor:
    return torch.as_tensor(markers.track[batch.frames.numpy()])


def test_the_root_pose_jacobian_matches_finite_differences(knee):
    chain, unknowns, batch = knee
    solved: RootPoseChain = unknowns.chain
    extended = unknowns.batch(batch)
    params = chain.geometry_parameters(["axes", "positions", "tracker_offsets"])
    theta = torch.cat([p.detach().reshape(-1) for p in params])
    rng = np.random.default_rng(3)
    q = chain.model.qpos0().expand(len(batch), -1) + torch.tensor(rng.normal(size=(6, 1)))
    xi = torch.tensor(rng.normal(size=(6, ROOT_COLUMNS)) * ([0.05] * 3 + [0.002] * 3))
    x = torch.cat([q, xi], dim=1)
    scales = (POS_SCALE, ROT_SCALE)
    residual, jt, jx = residual_jacobians(solved, params, theta, x, extended, None, *scales)
    lookup = {id(p): name for name, p in solved.named_parameters()}
    names, shapes = [lookup[id(p)] for p in params], [p.shape for p in params]
    sizes = [p.numel() for p in params]

    def weighted(tt: torch.Tensor, xx: torch.Tensor) -> torch.Tensor:
        values = [v.reshape(s) for v, s in zip(tt.split(sizes), shapes, strict=True)]
        state = dict(zip(names, values, strict=True))
        pred = torch.func.functional_call(solved, state, (xx, extended.anchor))
        return pose_residual(pred, extended.world, extended.mask, *scales).flatten(1)

    h = 1e-6
    with torch.no_grad():
        torch.testing.assert_close(residual, weighted(theta, x))
        for column in range(x.shape[1]):
            step = torch.zeros_like(x)
            step[:, column] = h
            numeric = (weighted(theta, x + step) - weighted(theta, x - step)) / (2 * h)
            torch.testing.assert_close(jx[..., column], numeric, rtol=1e-5, atol=1e-5)
        for column in range(theta.numel()):
            step = torch.zeros_like(theta)
            step[column] = h
            numeric = (weighted(theta + step, x) - weighted(theta - step, x)) / (2 * h)
            torch.testing.assert_close(jt[..., column], numeric, rtol=1e-5, atol=1e-5)
    assert float(jx[..., -ROOT_COLUMNS:].abs().max()) > 0.0  # the root's columns are live
