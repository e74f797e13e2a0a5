"""A short identification of the hand: simulated (fast), and the real recording (slow).

The real one needs ``../shared/data`` (skipped without it) and runs the whole pipeline, the
refinement of 7 joints included; the simulated one is the same few epochs, the refinement off.
"""

from __future__ import annotations

import numpy as np
import pytest

import kinid
from kinid.identify.learning.training import TrainSettings
from kinid.identify.run import IdentifyConfig, identify
from kinid.tools.simulate import perturb, simulate

from .conftest import REPO, SHARED_DATA

HAND = SHARED_DATA / "hand_testbench"
TRACKED = ["ZF_MCP", "ZF_PIP2", "ZF_PIP1", "ZF_DIP", "DAU_MCP", "DAU_PIP", "DAU_DIP"]


def test_a_few_epochs_on_a_simulated_hand_reduce_the_error():
    """The bundled hand, 3° / 3 mm off, 600 frames: 3 + 6 epochs of the autoencoder alone."""
    true = kinid.load_robot(REPO / "models" / "hand.xml")
    recording, _, _ = simulate(true, 600, seed=1, track=TRACKED)
    config = IdentifyConfig(
        refine=False, warmup_epochs=3, train=TrainSettings(epochs=6, batch_size=64)
    )
    run = identify(perturb(true, 3.0, 3.0, seed=2), recording, config)
    report = run.report
    assert report["data"]["anchor"] == "ZF_MCP" and report["refinement"] is None
    assert report["metrics"]["val_mse"] < 0.8 * report["start_metrics"]["val_mse"]
    thumb = report["joints"]["ZF_MCP_to_DAU_CMC"]
    # the thumb CMC body is untracked: its joint is seen from ZF_MCP and from DAU_MCP
    assert thumb["parent_frame"] == "ZF_MCP" and thumb["child_frame"] == "DAU_MCP"
    assert np.isfinite(run.angles).all() and run.angles.shape == (600, 7)


@pytest.mark.slow
@pytest.mark.skipif(not (HAND / "poses.npz").exists(), reason="no shared data")
def test_a_few_epochs_on_the_real_hand_reduce_the_error():
    recording = kinid.read_recording(HAND / "poses.npz")
    model = kinid.load_robot(HAND / "hand_init.xml")
    config = IdentifyConfig(warmup_epochs=3, train=TrainSettings(epochs=6, batch_size=512))
    run = identify(model, recording.select(np.arange(0, 3000, 2)), config)
    report = run.report
    assert report["data"]["anchor"] == "ZF_MCP"
    assert report["metrics"]["val_mse"] < 0.8 * report["start_metrics"]["val_mse"]
    thumb = report["joints"]["ZF_MCP_to_DAU_CMC"]
    # the thumb CMC body is untracked: its joint is seen from ZF_MCP and from DAU_MCP
    assert thumb["parent_frame"] == "ZF_MCP" and thumb["child_frame"] == "DAU_MCP"
    assert np.isfinite(run.angles).all() and run.angles.shape == (1500, 7)
