"""``kinid view MODEL --data RECORDING`` without a run: a prediction beside the measurements.

Slow group: each page runs the first stages of ``kinid identify`` (prepare, initial guess).
"""

from __future__ import annotations

import numpy as np
import pytest

import kinid
from kinid.recording.io import write_recording
from kinid.recording.recording import Recording
from kinid.view.estimate import READINGS_NOTE
from kinid.view.report import model_page

from .conftest import REPO
from .test_view_visuals import _scene_of

pytestmark = pytest.mark.slow

HAND = REPO / "models" / "hand.urdf"
DEMO = REPO / "models" / "hand_demo.npz"


def _decoded(scene: dict, key: str) -> np.ndarray:
    import base64

    return np.frombuffer(base64.b64decode(scene[key]), "<f4")


def test_a_model_and_a_recording_show_the_initial_guess_labelled_as_such() -> None:
    page = model_page(HAND, DEMO)
    scene = _scene_of(page)
    assert "no run: the prediction is kinid&#x27;s initial guess (functional start" in page
    assert scene["labels"]["ident"].startswith("initial guess")
    assert scene["angles"]["names"] and scene["frames"] > 100
    predicted = _decoded(scene, "predicted")
    assert np.isfinite(predicted).mean() > 0.9, "a prediction, not a blank"
    rms = [t["rms_mm"] for t in scene["tracked"] if t["rms_mm"] is not None]
    assert len(rms) == len(scene["tracked"]) and max(rms) < 20.0  # the guess is near the data
    start = _decoded(scene, "line_start")
    assert np.isfinite(start).all()  # the model file's lines beside the guess's


def test_joint_readings_are_predicted_at_as_they_were_read(tmp_path) -> None:
    from kinid.tools.calibration_sim import simulate_calibration
    from kinid.tools.simulate import perturb

    arm = REPO / "models" / "arm_6dof.urdf"
    recording, _ = simulate_calibration(perturb(kinid.load_robot(arm), 0.5, 2.0), "flange", 40)
    write_recording(recording, tmp_path / "cal.npz")
    page = model_page(arm, tmp_path / "cal.npz")
    scene = _scene_of(page)
    assert READINGS_NOTE.replace("'", "&#x27;") in page
    assert np.isfinite(_decoded(scene, "predicted")).all()
    angles = _decoded(scene["angles"], "values")
    read = np.stack([recording.joints[n] for n in kinid.load_robot(arm).joint_names], 1)
    assert angles == pytest.approx(np.degrees(read).ravel(), abs=1e-4)  # at the readings


def test_data_kinid_cannot_predict_from_show_the_measurements_and_say_why(tmp_path) -> None:
    model = kinid.load_robot(HAND)
    points = {"DAU_TIP": np.random.default_rng(0).normal(size=(50, 3)) * 0.01}
    write_recording(Recording(poses={}, points=points), tmp_path / "points.npz")
    page = model_page(HAND, tmp_path / "points.npz")
    scene = _scene_of(page)
    assert "no prediction (the model stands at zero): " in page
    assert "every body is measured by position only" in page  # why, as identify says it
    assert [t["name"] for t in scene["tracked"]] == ["DAU_TIP"]
    assert np.isfinite(_decoded(scene, "measured")).all()
    assert not np.isfinite(_decoded(scene, "predicted")).any()
    assert model.n_dof == len(scene["angles"]["names"])
