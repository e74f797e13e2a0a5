"""Per-frame inverse kinematics with fixed geometry."""

from __future__ import annotations

import numpy as np
import torch

import kinid
from kinid.identify.chain import TrackedChain
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.refinement.ik import solve_ik
from kinid.tools.simulate import simulate

from .conftest import REPO

HAND_BODIES = ["ZF_MCP", "ZF_PIP2", "ZF_PIP1", "ZF_DIP", "DAU_MCP", "DAU_PIP", "DAU_DIP"]


def test_ik_recovers_true_coordinates_of_noise_free_frames():
    model = kinid.load_robot(REPO / "models" / "hand.xml")
    recording, _, q_true = simulate(
        model, 64, noise_mm=0.0, noise_deg=0.0, seed=7, track=HAND_BODIES
    )
    chain = TrackedChain(kinid.load_robot(REPO / "models" / "hand.xml"), HAND_BODIES)
    dataset = PoseDataset(recording, chain, val_fraction=0.0)
    batch = dataset.batch(np.arange(64))
    generator = torch.Generator().manual_seed(0)
    noise = torch.randn(64, model.n_dof, dtype=torch.float64, generator=generator)
    start = torch.tensor(q_true) + 0.2 * noise
    q = solve_ik(chain, batch, start)
    assert torch.allclose(q, torch.tensor(q_true), atol=1e-7)


def test_ik_solves_the_three_hinge_knee_from_its_file_pose():
    model = kinid.load_robot(REPO / "models" / "knee_3dof.xml")
    recording, _, q_true = simulate(
        model, 16, noise_mm=0.0, noise_deg=0.0, seed=2, track=["femur", "tibia"]
    )
    chain = TrackedChain(kinid.load_robot(REPO / "models" / "knee_3dof.xml"), ["femur", "tibia"])
    recording.poses["femur"][3] = np.nan  # no anchor: IK cannot place the frame, stays put
    dataset = PoseDataset(recording.select(np.r_[0:3, 4:16].repeat(2)), chain, val_fraction=0.0)
    batch = dataset.batch(np.arange(4))
    q = solve_ik(chain, batch, model.qpos0())
    pred = chain(q, batch.anchor)
    assert torch.allclose(pred, batch.world, atol=1e-8)


def test_ik_in_chunks_equals_ik_in_one_go():
    """Long recordings are solved a chunk at a time; the result must not depend on it."""
    model = kinid.load_robot(REPO / "models" / "hand.xml")
    recording, _, q_true = simulate(model, 50, seed=3, track=HAND_BODIES)
    chain = TrackedChain(kinid.load_robot(REPO / "models" / "hand.xml"), HAND_BODIES)
    batch = PoseDataset(recording, chain, val_fraction=0.0).batch(np.arange(50))
    start = torch.tensor(q_true) + 0.1
    whole = solve_ik(chain, batch, start)
    chunked = solve_ik(chain, batch, start, chunk=7)
    assert torch.allclose(whole, chunked, atol=1e-9)
