"""Each built-in regularizer drives a short identification of the knee, the refinement off.

The fast counterpart of ``test_identify.py::test_knee_axis_recovered_within_one_degree`` (5000
frames and the whole pipeline, marked slow): the same bounds, reached by the autoencoder alone on
1000 frames with a higher geometry learning rate, so what is tested is the regularizer's loss
driving the geometry, not the Levenberg-Marquardt stage.
"""

from __future__ import annotations

import pytest

from kinid.identify.learning.training import TrainSettings
from kinid.identify.run import IdentifyConfig, identify
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.tools.evaluate import compare_joints, summary

from .conftest import tilted_knee

SHORT = TrainSettings(epochs=20, batch_size=64, geometry_lr=3e-3)


@pytest.mark.parametrize("reg", ["ae", "ica", "vae"])
def test_a_short_run_of_each_regularizer_finds_the_knee_axis(short_knee, reg):
    """Start 8° and 1 cm off; 1000 frames, 0.5 mm / 0.2° noise; 5 + 20 epochs, no refinement."""
    recording, truth = short_knee
    tracked = {"femur": "femur", "tibia": "tibia"}
    start = summary(compare_joints({"joints": joint_geometry(tilted_knee(8.0), tracked)}, truth))
    assert start["max_axis_deg"] > 7.9
    config = IdentifyConfig(
        reg=reg, seed=1, init="file", refine=False, warmup_epochs=5, train=SHORT
    )
    run = identify(tilted_knee(8.0), recording, config)
    assert run.refinement is None and run.report["refinement"] is None
    errors = summary(compare_joints(run.report, truth))
    assert errors["entries"] == 2  # both sides of the one joint
    assert errors["max_axis_deg"] < 1.0 and errors["max_line_mm"] < 1.0
    metrics = run.report["metrics"]
    assert 0.8 < metrics["val_pos_rmse_mm"] < 5.0
    assert 0.3 < metrics["val_rot_rmse_deg"] < 2.0
    assert metrics["val_mse"] < 0.1 * run.report["start_metrics"]["val_mse"]
    assert run.report["config"]["reg"] == reg and run.report["regularizer"]["name"] == reg
