"""``report.html``: one self-contained file per run, with the 3D scene, tables and figures.

:func:`write_run_html` writes it for a run that just finished (``kinid identify`` calls it when
the figures are drawn); :func:`write_dir_html` writes it for a run directory on disk (``kinid
report RUN_DIR --html``), reading ``report.json``, ``identified.urdf``, ``angles.csv``, the start
model and, when it can still be found, the recording. The playback keeps at most
:data:`REPORT_FRAMES` frames; the angle plot at most :data:`PLOT_POINTS` samples.
"""

from __future__ import annotations

import csv
import html
from pathlib import Path

import numpy as np

from kinid.atomic import atomic_write_text
from kinid.errors import DataError
from kinid.view.page import png_data_uri, scene_page
from kinid.view.scene import pack, subsample
from kinid.view.tables import report_sections
from kinid.view.visuals import read_visuals

__all__ = [
    "REPORT_FILE_HTML",
    "REPORT_FRAMES",
    "PLOT_POINTS",
    "angles_block",
    "load_run_dir",
    "model_page",
    "run_page",
    "write_dir_html",
    "write_run_html",
]

REPORT_FILE_HTML = "report.html"
REPORT_FRAMES = 600
"""Frames of the recording the report's playback keeps, spread evenly."""
PLOT_POINTS = 3000
"""Samples per joint the report's angle plot keeps."""


def angles_block(names: list[str], angles: np.ndarray, times: np.ndarray, limit: int) -> dict:
    """The angle plot's data: joint names, times and angles (degrees) of at most ``limit`` rows."""
    keep = subsample(len(angles), limit)
    return {
        "names": list(names),
        "time": pack(np.asarray(times, float)[keep]),
        "values": pack(np.degrees(np.asarray(angles, float)[keep])),
    }


def _figures(directory: Path) -> dict:
    return {
        "training: losses per epoch and validation errors": png_data_uri(
            directory / "training.png"
        ),
        "axes: start (dashed) vs identified": png_data_uri(directory / "axes.png"),
    }


def run_page(
    start,
    identified,
    angles: np.ndarray | None,
    recording,
    report: dict,
    *,
    model_path: str | Path | None,
    figures_dir: Path | None = None,
    max_frames: int | None = REPORT_FRAMES,
    plot_points: int | None = PLOT_POINTS,
    notes: list[str] | None = None,
    model_options: dict | None = None,
    labels: dict[str, str] | None = None,
    predict: bool = True,
    title: str | None = None,
) -> str:
    """The HTML page of a run (what ``report.html`` holds and ``kinid view`` serves).

    Args:
        start: The start model (None: no start lines).
        identified: The identified model, with its trackers.
        angles: ``(m, n_dof)`` joint coordinates per frame, or None.
        recording: The recording, or None.
        report: ``report.json``'s content.
        model_path: The model file whose visuals are drawn.
        figures_dir: Where the run's PNGs are (inlined), or None.
        max_frames: Frames the playback keeps.
        plot_points: Samples per joint the angle plot keeps.
        notes: One-line notes shown first.
        model_options: :func:`kinid.load_robot`'s xacro keywords the model was read with.
        labels: The viewer's legend texts (``ident``, ``start``) where they are not a run's.
        predict: False: the tracked bodies are measured only (see
            :func:`kinid.view.scene.build_scene`).
        title: The page's title (default: ``kinid: MODEL``).
    """
    from kinid.view.scene import build_scene

    notes = list(notes or [])
    title = title or f"kinid: {identified.name}"
    scene = build_scene(
        start, identified, angles, recording, report, max_frames=max_frames, predict=predict
    )
    if labels:
        scene["labels"] = dict(labels)
    xacro = {k: v for k, v in (model_options or {}).items() if k in ("xacro_args", "packages")}
    visuals = read_visuals(model_path, **xacro)
    notes += visuals.pop("visual_notes")
    scene.update(visuals)
    if visuals["missing_meshes"]:
        notes.append(
            "meshes not found or unreadable, drawn as frames: "
            + ", ".join(visuals["missing_meshes"])
        )
    if angles is not None and len(angles):
        times = recording.time if recording is not None and recording.time is not None else None
        times = times if times is not None and len(times) == len(angles) else np.arange(len(angles))
        scene["angles"] = angles_block(list(identified.joint_names), angles, times, plot_points)
    calibration = bool((report.get("joint_readings") or {}).get("coordinates"))
    sections = report_sections(report, _figures(figures_dir) if figures_dir else {}, notes)
    names = ", ".join(html.escape(b["name"]) for b in scene["bodies"])
    sections += f"<h2>Bodies</h2><p>{names}</p>"
    return scene_page(scene, title, sections, arrows=calibration)


def write_run_html(run, directory: str | Path, report: dict | None = None) -> Path:
    """Write ``report.html`` of a finished run into ``directory`` (beside its figures).

    Args:
        run: A finished :class:`kinid.identify.run.IdentifyRun`.
        directory: Where its other files are being written (the PNGs are inlined from there).
        report: The report as written (default: ``run.report``).
    """
    from kinid.runs.run_files import model_options

    directory = Path(directory)
    report = run.report if report is None else report
    model = report.get("model") or {}
    page = run_page(
        run.initial,
        run.model,
        run.angles,
        run.recording,
        report,
        model_path=model.get("source_abs") or model.get("source"),
        figures_dir=directory,
        model_options=model_options(model),
    )
    path = directory / REPORT_FILE_HTML
    atomic_write_text(path, page)
    return path


def _read_angles(path: Path, names: list[str]) -> tuple[np.ndarray | None, np.ndarray | None]:
    if not path.is_file():
        return None, None
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return None, None
    value = lambda text: float(text) if text not in ("", None) else np.nan  # noqa: E731
    angles = np.array([[value(r.get(n)) for n in names] for r in rows], float)
    times = np.array([value(r["time"]) for r in rows]) if "time" in rows[0] else None
    return angles, times


def load_run_dir(directory: str | Path) -> dict:
    """A run directory's parts for :func:`run_page`: models, angles, recording, report, notes.

    Raises:
        DataError: Not a run directory (no ``report.json``), a damaged report, or no
            ``identified.urdf``.
    """
    from kinid.model.load import load_robot
    from kinid.runs.run_files import find_input, model_options, read_json

    directory = Path(directory)
    if not (directory / "report.json").is_file():
        raise DataError("not a kinid identify run directory (no report.json)", path=directory)
    report = read_json(directory / "report.json", dict)
    if not isinstance(report.get("joints"), dict) or not isinstance(report.get("model"), dict):
        raise DataError(
            "is from an older or other kinid (no joints or model); rerun kinid identify",
            path=directory / "report.json",
        )
    if not (directory / "identified.urdf").is_file():
        raise DataError("no identified.urdf next to report.json", path=directory)
    identified = load_robot(directory / "identified.urdf")
    notes: list[str] = []
    start, model_path = None, None
    try:
        model_path = find_input(directory, report["model"])
        start = load_robot(model_path, **model_options(report["model"]))
    except Exception as exc:  # noqa: BLE001 - the view still draws the identified model
        notes.append(f"start model not drawn: {exc}")
    angles, times = _read_angles(directory / "angles.csv", list(identified.joint_names))
    recording = None
    data = report.get("data") or {}
    try:
        recording = _recording(
            directory, data, report.get("config") or {}, 0 if angles is None else len(angles)
        )
    except Exception as exc:  # noqa: BLE001 - no measured points, the model still plays
        notes.append(f"recording not shown: {exc}")
    return {
        "start": start,
        "identified": identified,
        "angles": angles,
        "recording": recording,
        "report": report,
        "model_path": model_path or directory / "identified.urdf",
        "model_options": model_options(report["model"]) if model_path else {},
        "notes": notes,
    }


def _recording(directory: Path, data: dict, config: dict, n_frames: int):
    from kinid.recording.io import read_recording
    from kinid.runs.run_files import find_input

    if not data.get("source"):
        raise DataError("report.json names no recording", path=directory / "report.json")
    path = find_input(directory, data)
    recording = read_recording(path, units=data.get("units"), mapping=data.get("map") or None)
    if n_frames and recording.n_frames != n_frames:
        raise DataError(
            f"has {recording.n_frames} frames, angles.csv {n_frames} (read with other options?)",
            path=path,
        )
    return recording


def parts_page(
    parts: dict, figures_dir: Path | None, max_frames: int | None = REPORT_FRAMES
) -> str:
    """:func:`run_page` of what :func:`load_run_dir` read."""
    return run_page(
        parts["start"],
        parts["identified"],
        parts["angles"],
        parts["recording"],
        parts["report"],
        model_path=parts["model_path"],
        figures_dir=figures_dir,
        max_frames=max_frames,
        notes=parts["notes"],
        model_options=parts.get("model_options"),
        labels=parts.get("labels"),
        predict=parts.get("predict", True),
        title=parts.get("title"),
    )


def write_dir_html(directory: str | Path, out: str | Path | None = None) -> Path:
    """Write ``report.html`` of a run directory on disk (``kinid report RUN_DIR --html``)."""
    directory = Path(directory)
    page = parts_page(load_run_dir(directory), directory)
    path = Path(out) if out else directory / REPORT_FILE_HTML
    atomic_write_text(path, page)
    return path


def model_page(model_path: str | Path, data_path: str | Path | None = None, **model_options) -> str:
    """The page of a model without a run (``kinid view MODEL [--data RECORDING]``).

    Without a recording the model stands at zero. With one, its measured trackers and points
    play back beside the model's prediction: at the recording's joint readings, or else at
    kinid's initial guess (:mod:`kinid.view.estimate`); the page says which.
    """
    from kinid.model.load import load_robot
    from kinid.recording.io import read_recording
    from kinid.view.estimate import estimate_parts

    model = load_robot(model_path, **model_options)
    if data_path is None:
        report = {"model": {"source": str(model_path)}}
        return run_page(
            model, model, None, None, report, model_path=model_path, model_options=model_options
        )
    parts = estimate_parts(model, read_recording(data_path), model_path)
    parts["model_options"] = model_options
    parts["title"] = f"kinid: {model.name} (no run)"
    return parts_page(parts, None)
