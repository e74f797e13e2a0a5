"""Train/validation split, masks and usable frames."""

from __future__ import annotations

import numpy as np
import pytest

import kinid
from kinid.identify.chain import TrackedChain
from kinid.identify.learning.dataset import MIN_TRAIN_FRAMES, PoseDataset
from kinid.tools.simulate import simulate

from .conftest import REPO


def _knee():
    return kinid.load_robot(REPO / "models" / "knee_1dof.urdf")


@pytest.fixture
def recording():
    rec, _, _ = simulate(_knee(), 200, seed=0)
    return rec


def test_validation_is_the_last_fraction_in_time_order(recording):
    shuffled = np.random.default_rng(1).permutation(200)
    rec = recording.select(shuffled)  # frames out of time order in the file
    dataset = PoseDataset(rec, TrackedChain(_knee(), rec.bodies), val_fraction=0.1)
    assert len(dataset.val_frames) == 20 and len(dataset.train_frames) == 180
    assert rec.time[dataset.val_frames].min() > rec.time[dataset.train_frames].max()


def test_missing_body_is_masked_missing_anchor_makes_the_frame_unusable(recording):
    recording.poses["tibia"][10:20] = np.nan
    recording.poses["femur"][30:35] = np.nan
    dataset = PoseDataset(recording, TrackedChain(_knee(), recording.bodies))
    assert not dataset.usable[10:20].any() and not dataset.usable[30:35].any()
    assert dataset.usable.sum() == 185
    assert not set(dataset.train_frames) & set(range(10, 20))
    batch = dataset.batch(np.array([0, 1]))
    assert batch.mask.all() and batch.anchor.shape == (2, 3, 4)
    # relative poses: the anchor itself becomes the identity
    assert np.allclose(batch.relative[:, 0, :, :3].numpy(), np.eye(3))


def test_too_few_or_no_usable_frames_are_refused(recording):
    with pytest.raises(kinid.DataError, match=f"at least {MIN_TRAIN_FRAMES}"):
        PoseDataset(recording.select(np.arange(15)), TrackedChain(_knee(), recording.bodies))
    recording.poses["tibia"][:] = np.nan
    with pytest.raises(kinid.DataError, match="no frame measures the anchor 'femur'"):
        PoseDataset(recording, TrackedChain(_knee(), recording.bodies))


def test_batches_cover_every_training_frame_once(recording):
    import torch

    dataset = PoseDataset(recording, TrackedChain(_knee(), recording.bodies))
    chunks = dataset.train_batches(64, torch.Generator().manual_seed(0))
    frames = np.concatenate(chunks)
    assert sorted(frames) == sorted(dataset.train_frames) and max(map(len, chunks)) == 64
    batch = dataset.batch(frames[:5])
    assert (batch.index.numpy() == np.searchsorted(dataset.train_frames, frames[:5])).all()
