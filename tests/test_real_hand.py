"""A short identification on the real hand recording (skipped without ../shared/data)."""

from __future__ import annotations

import numpy as np
import pytest

import kinid
from kinid.identify.run import IdentifyConfig, identify
from kinid.identify.training import TrainSettings

from .conftest import SHARED_DATA

HAND = SHARED_DATA / "hand_testbench"
pytestmark = pytest.mark.skipif(not (HAND / "poses.npz").exists(), reason="no shared data")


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
