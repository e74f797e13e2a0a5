"""The drawing process: the same figures as drawing in-process, and never a lost figure."""

from __future__ import annotations

import pytest

from kinid.tools import figure_drawing
from kinid.tools.figure_worker import FigureWorker

PNG = b"\x89PNG\r\n\x1a\n"

TRAINING = {
    "epochs": [1, 2, 3],
    "train_loss": [3.0, 2.0, 1.5],
    "val_loss": [3.5, 2.2, 1.9],
    "best_epoch": 3,
    "seconds": [0.1, 0.2, 0.3],
    "val_pos_mm": [2.0, 1.5, 1.4],
    "val_rot_deg": [0.5, 0.4, 0.35],
    "loss_label": "loss",
    "title": "a run",
}
AXES = {
    "bones": [([0.0, 0.0, 0.0], [0.0, 0.0, -0.4])],
    "axes": {
        "initial": [([-0.02, 0.0, -0.4], [0.02, 0.0, -0.4])],
        "identified": [([-0.02, 0.001, -0.4], [0.02, 0.0, -0.4])],
    },
    "limits": [(-0.2, 0.2), (-0.2, 0.2), (-0.4, 0.0)],
    "title": "axes",
}


def test_the_worker_draws_what_this_process_draws(tmp_path):
    figure_drawing.draw_training(TRAINING, tmp_path / "here-training.png")
    figure_drawing.draw_axes(AXES, tmp_path / "here-axes.png")
    with FigureWorker() as worker:
        assert worker._process is not None
        worker.submit("training", TRAINING, tmp_path / "training.png")
        worker.submit("axes", AXES, tmp_path / "axes.png")
        worker.finish()
        assert worker._process is not None  # it answered both: still there for more
    for name in ("training", "axes"):
        drawn = (tmp_path / f"{name}.png").read_bytes()
        assert drawn.startswith(PNG)
        assert drawn == (tmp_path / f"here-{name}.png").read_bytes()


def test_answers_written_before_finish_are_all_read(tmp_path, monkeypatch):
    """The worker may answer 'ready' and every figure before finish() asks: none is waited for.

    (A buffered readline after select took both lines at once, and the next select then waited
    ANSWER_TIMEOUT_S for an answer that had already come: a 2-minute stall of identify.)
    """
    import time

    import kinid.tools.figure_worker as figure_worker

    monkeypatch.setattr(figure_worker, "ANSWER_TIMEOUT_S", 20.0)
    with FigureWorker() as worker:
        worker.submit("training", TRAINING, tmp_path / "training.png")
        worker.submit("axes", AXES, tmp_path / "axes.png")
        deadline = time.monotonic() + 20
        while not (tmp_path / "axes.png").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.2)  # its answers are in the pipe
        monkeypatch.setitem(figure_drawing.DRAWERS, "training", _must_not_draw_here)
        monkeypatch.setitem(figure_drawing.DRAWERS, "axes", _must_not_draw_here)
        worker.finish()
        assert worker._process is not None  # both answers read: it is still there


def _must_not_draw_here(data, path):
    raise AssertionError("drawn in this process: the worker's answer was not read")


def test_a_dead_worker_leaves_the_figures_to_this_process(tmp_path):
    with FigureWorker() as worker:
        worker._process.kill()
        worker._process.wait()
        worker.submit("training", TRAINING, tmp_path / "training.png")
        worker.submit("axes", AXES, tmp_path / "axes.png")
        worker.finish()
        assert worker._process is None
    assert (tmp_path / "training.png").read_bytes().startswith(PNG)
    assert (tmp_path / "axes.png").read_bytes().startswith(PNG)


def test_a_figure_the_worker_cannot_draw_fails_here_with_its_error(tmp_path):
    bad = {**TRAINING, "epochs": [1, 2]}  # 2 epochs, 3 losses
    with FigureWorker() as worker:
        worker.submit("training", bad, tmp_path / "training.png")
        with pytest.raises(ValueError):
            worker.finish()  # drawn again here, where the error surfaces
        assert worker._process is not None  # it said why: still usable
        worker.submit("axes", AXES, tmp_path / "axes.png")
        worker.finish()
    assert (tmp_path / "axes.png").read_bytes().startswith(PNG)


def test_without_a_worker_every_figure_is_drawn_here(tmp_path):
    with FigureWorker(start=False) as worker:
        worker.submit("axes", AXES, tmp_path / "axes.png")
        worker.finish()
    assert (tmp_path / "axes.png").read_bytes().startswith(PNG)
