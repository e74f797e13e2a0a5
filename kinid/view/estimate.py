"""A model and a recording without a run: kinid's cheapest honest prediction, labelled as such.

``kinid view MODEL --data RECORDING`` has nothing identified to show beside the measured
trackers and points. :func:`estimate_parts` runs the first stages of ``kinid identify`` —
``prepare``, ``initial guess`` and ``report``; no training, no refinement — and shows what they
predict:

- with joint readings for every coordinate: the prediction at the readings, the trackers and
  the base placed by the calibration start (:mod:`kinid.identify.start.calibration_start`);
- otherwise: the initial guess (the functional start's hinge lines and tracker offsets,
  :mod:`kinid.identify.start.functional_start`), at the angles of the encoder fitted to it.

The page says which, first, and the model file's own lines stay drawn as the start's. Where
``prepare`` refuses the data (no body of the model measured, positions alone without joint
readings, ...), the measured bodies are shown without a prediction and the page says why.
"""

from __future__ import annotations

import copy

import numpy as np

from kinid.errors import KinidError

__all__ = ["estimate_parts", "READINGS_NOTE", "GUESS_NOTE"]

READINGS_NOTE = (
    "no run: the prediction is at the recording's joint readings, with the trackers and base "
    "placed by kinid's calibration start, not identified (kinid identify calibrates the model)"
)
GUESS_NOTE = (
    "no run: the prediction is kinid's initial guess ({method}), at the angles of the encoder "
    "fitted to it, not an identification (kinid identify gives one)"
)
_METHODS = {
    "functional": "functional start: hinges on the data's functional axes",
    "file": "the model file's joints, trackers placed from a reference frame",
}


def estimate_parts(model, recording, model_path) -> dict:
    """The parts of :func:`kinid.view.report.run_page` for ``model`` and ``recording``, no run.

    Args:
        model: The model as its file gives it (not changed).
        recording: The recording.
        model_path: The model's file (its visuals).

    Returns:
        ``start``, ``identified``, ``angles``, ``recording``, ``report``, ``model_path``,
        ``notes`` (the first says what the prediction is), ``labels`` (the viewer's legend)
        and ``predict`` (False where no prediction could be made).
    """
    from kinid.identify.config import IdentifyConfig
    from kinid.identify.run import identify
    from kinid.identify.stages.initial_guess import InitialGuessStage
    from kinid.identify.stages.prepare import PrepareStage
    from kinid.identify.stages.report import ReportStage

    guess = copy.deepcopy(model)
    try:
        run = identify(
            guess,
            recording,
            IdentifyConfig(),
            stages=(PrepareStage(), InitialGuessStage(), ReportStage()),
        )
    except KinidError as exc:
        return _measured_only(model, recording, model_path, str(exc))
    method = (run.initial_guess or {}).get("method", "")
    if method == "readings":
        note, line = READINGS_NOTE, "line at the calibration start (no run)"
    else:
        note = GUESS_NOTE.format(method=_METHODS.get(method, method or "initial guess"))
        line = "initial guess's line (no run, so no verdict)"
    return {
        "start": model,
        "identified": run.model,
        "angles": run.angles,
        "recording": run.recording,
        "report": run.report,
        "model_path": model_path,
        "notes": [note],
        "labels": {"ident": line, "start": "the model file's line (dashed)"},
        "predict": True,
    }


def _measured_only(model, recording, model_path, reason: str) -> dict:
    """The model at zero and the measured bodies it has, with no prediction, and why."""
    shown = copy.deepcopy(model)
    for body in [*recording.poses, *recording.points]:
        if body in shown.frame_names:
            shown.add_tracker(body)
    return {
        "start": model,
        "identified": shown,
        "angles": np.zeros((recording.n_frames, model.n_dof)),
        "recording": recording,
        "report": {"model": {"source": str(model_path)}},
        "model_path": model_path,
        "notes": [f"no prediction (the model stands at zero): {reason}"],
        "labels": {"ident": "the model file's line (no run)"},
        "predict": False,
    }
