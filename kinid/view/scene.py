"""The 3D scene of a run, as plain data: what ``report.html`` and ``kinid view`` draw.

:func:`build_scene` takes a run's parts (the start and identified models, the joint angles per
frame, the recording, ``report.json``'s dict) and returns one JSON-ready dict. Arrays per frame
are little-endian ``float32`` bytes in base64 (:func:`pack`): a 3000-frame hand is a few hundred
kilobytes, written in milliseconds. Everything is in the data's world frame: an anchored chain is
placed by its anchor's measured pose in each frame, a registered one by ``report["registration"]``.

Per frame (``F`` frames kept of the recording, ``B`` bodies, ``L`` joint lines, ``T`` tracked):
``poses`` ``(F, B, 12)`` (row-major ``[R | t]``), ``line_ident`` / ``line_start`` ``(F, L, 6)``
(point, unit axis), ``measured`` / ``predicted`` / ``predicted_start`` ``(F, T, 3)`` (NaN where
not measured) and ``residual_mm`` ``(F, T)``. The start model's prediction uses the identified
trackers and base placement, so "before" differs from "after" by the joints alone.
"""

from __future__ import annotations

import base64
import math

import numpy as np
import torch

from kinid.model.kernel import joint_frames
from kinid.model.kinematic_model import TRACKER, KinematicModel
from kinid.model.trackers import written_tracker_name

__all__ = ["build_scene", "line_uncertainty", "pack", "subsample", "verdict_class", "SCENE_VERSION"]

SCENE_VERSION = 1
"""Bumped when the scene's layout changes (the viewer checks it)."""


def pack(array) -> str:
    """``array`` as little-endian float32 bytes in base64."""
    return base64.b64encode(np.ascontiguousarray(array, dtype="<f4").tobytes()).decode("ascii")


def subsample(n_frames: int, limit: int | None) -> np.ndarray:
    """At most ``limit`` frame indices spread evenly over ``n_frames`` (all when None)."""
    if limit is None or n_frames <= limit:
        return np.arange(n_frames)
    return np.unique(np.linspace(0, n_frames - 1, limit).round().astype(int))


def verdict_class(verdict: str | None) -> str:
    """``determined`` / ``poorly`` / ``not`` / ``unknown`` of a joint's identifiability text."""
    text = (verdict or "").lower()
    if text.startswith("not"):
        return "not"
    if "poor" in text or "weak" in text:
        return "poorly"
    if "determined" in text:
        return "determined"
    return "unknown"


def _invert(a: np.ndarray) -> np.ndarray:
    rot = np.swapaxes(a[..., :3], -1, -2)
    return np.concatenate([rot, -(rot @ a[..., 3:])], axis=-1)


def _np_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.concatenate([a[..., :3] @ b[..., :3], a[..., :3] @ b[..., 3:] + a[..., 3:]], axis=-1)


def _lines(model: KinematicModel, q: torch.Tensor) -> list[tuple[str, int, np.ndarray]]:
    """``(joint, k, (m, 6) point and axis in the model's world)`` of every joint line."""
    frames = joint_frames(model, q)
    out = []
    for name, pose in frames.items():
        pose = pose.numpy()
        for k, line in enumerate(model.joint(name).lines()):
            axis = np.zeros(3) if line.axis is None else np.asarray(line.axis, float)
            point = pose[:, :, :3] @ np.asarray(line.point, float) + pose[:, :, 3]
            out.append((name, k, np.concatenate([point, pose[:, :, :3] @ axis], axis=1)))
    return out


def tracker_frame(model: KinematicModel, body: str) -> str | None:
    """The frame of ``model`` that is ``body``'s tracker (added by a run, or read from a file)."""
    written = written_tracker_name(body)
    if written in model.frame_names:
        return written
    for name in model.frame_names:
        if model.frame_kind(name) == TRACKER and model.parent(name) == body:
            return name
    return None


def _bodies(model: KinematicModel) -> list[str]:
    return [
        n
        for n in model.frame_names
        if model.frame_kind(n) != TRACKER and not n.endswith("__tracker")
    ]


def _std_entry(std: dict, key: str, k: int) -> float | None:
    values = std.get(key + "s_in_parent_" + ("deg" if key == "axe" else "mm"))
    if isinstance(values, list) and k < len(values) and values[k] is not None:
        return float(values[k])
    return None


def line_uncertainty(entry: dict | None, k: int) -> tuple[float | None, float | None]:
    """``(axis std in degrees, line std in mm)`` of line ``k`` of a report's joint entry."""
    std = (entry or {}).get("std") or {}
    return _std_entry(std, "axe", k), _std_entry(std, "point", k)


def _joint_lines(report: dict, lines) -> list[dict]:
    joints = report.get("joints") or {}
    out = []
    for name, k, _ in lines:
        entry = joints.get(name) or {}
        axis_std, line_std = line_uncertainty(entry, k)
        out.append(
            {
                "joint": name,
                "k": k,
                "verdict": entry.get("identifiability") or "",
                "class": verdict_class(entry.get("identifiability")),
                "axis_std_deg": axis_std,
                "line_std_mm": line_std,
            }
        )
    return out


def _base(report: dict, recording, model, q, trackers: dict[str, str], keep) -> np.ndarray:
    """``(F, 3, 4)`` data world ← model world in each kept frame."""
    n = len(keep)
    anchor = (report.get("data") or {}).get("anchor")
    if recording is not None and anchor in trackers and anchor in recording.poses:
        frame = trackers[anchor]
        with torch.no_grad():
            pred = model.forward_affine(q, frames=[frame])[frame].double().numpy()
        measured = recording.poses[anchor][keep][:, :3, :].astype(float)
        base = _np_compose(measured, _invert(pred))
        good = np.isfinite(base).all(axis=(1, 2))
        if good.any():
            fill = base[np.flatnonzero(good)[0]]
            base[~good] = fill  # a frame where the anchor was lost: the first good placement
            return base
    registration = report.get("registration")
    matrix = np.eye(4)[:3]
    if isinstance(registration, list) and np.shape(registration) == (4, 4):
        matrix = np.asarray(registration, float)[:3]
    return np.broadcast_to(matrix, (n, 3, 4)).copy()


def _flags(report: dict, keep: np.ndarray) -> dict:
    refinement = report.get("refinement") or {}
    outliers = (refinement.get("outlier_frames") or {}).get("frames") or []
    position = {int(f): i for i, f in enumerate(keep)}
    marked = sorted({position[f] for f in outliers if isinstance(f, int) and f in position})
    return {
        "outlier": marked,
        "outlier_total": len(outliers),
        "rescued_total": int(refinement.get("rescued_frames") or 0),
    }


def build_scene(
    start: KinematicModel | None,
    identified: KinematicModel,
    angles: np.ndarray | None,
    recording=None,
    report: dict | None = None,
    *,
    times: np.ndarray | None = None,
    max_frames: int | None = 400,
    title: str = "",
    predict: bool = True,
) -> dict:
    """The scene of a run (see the module's text for its layout).

    Args:
        start: The start model (None: no start lines, no "before" residuals).
        identified: The identified model, with its trackers (as a run holds it, or as
            ``identified.urdf`` writes them).
        angles: ``(m, n_dof)`` joint coordinates per frame (None: one frame at zero).
        recording: The recording the angles belong to (None: no measured points).
        report: ``report.json``'s content (verdicts, std, anchor, registration, outliers).
        times: ``(m,)`` time stamps (default: the recording's, else the frame index).
        max_frames: Frames kept for the playback, spread evenly (None: all).
        title: Shown above the scene.
        predict: Whether the model's positions of the tracked bodies are a prediction (False:
            the measured ones alone are shown, NaN where predicted).

    Returns:
        A JSON-ready dict.
    """
    report = report or {}
    if angles is None or len(angles) == 0:
        angles = np.zeros((1, identified.n_dof))
    angles = np.asarray(angles, float)
    keep = subsample(len(angles), max_frames)
    q = torch.tensor(np.nan_to_num(angles[keep]), dtype=identified.dtype)
    bodies = _bodies(identified)
    tracked = list(recording.poses) + list(recording.points) if recording is not None else []
    trackers = {b: f for b in tracked if b in bodies and (f := tracker_frame(identified, b))}
    with torch.no_grad():
        world = identified.forward_affine(q, frames=bodies)
        base = _base(report, recording, identified, q, trackers, keep)
        poses = np.stack([_np_compose(base, world[b].double().numpy()) for b in bodies], 1)
        ident_lines = _lines(identified, q)
        start_lines = _lines(start, q.to(start.dtype)) if start is not None else []
    line_ident = _lines_in(base, [arr for _, _, arr in ident_lines])
    start_by_key = {(j, k): arr for j, k, arr in start_lines}
    line_start = _lines_in(
        base,
        [start_by_key.get((j, k), np.full_like(arr, np.nan)) for j, k, arr in ident_lines],
    )
    scene = {
        "version": SCENE_VERSION,
        "title": title or identified.name,
        "bodies": [
            {"name": b, "parent": bodies.index(p) if (p := identified.parent(b)) in bodies else -1}
            for b in bodies
        ],
        "frames": len(keep),
        "frame_index": keep.tolist(),
        "time": pack(_times(times, recording, len(angles))[keep]),
        "poses": pack(poses.reshape(len(keep), len(bodies), 12)),
        "lines": _joint_lines(report, ident_lines),
        "line_ident": pack(line_ident),
        "line_start": pack(line_start),
        "flags": _flags(report, keep),
        "size": _size(poses),
    }
    scene.update(_measurements(recording, trackers, identified, start, q, base, keep, predict))
    return scene


def _lines_in(base: np.ndarray, arrays: list[np.ndarray]) -> np.ndarray:
    """``(F, L, 6)``: each line's point and axis carried into the data's world."""
    if not arrays:
        return np.zeros((base.shape[0], 0, 6))
    lines = np.stack(arrays, 1)  # (F, L, 6)
    rot = base[:, None, :, :3]
    point = (rot @ lines[..., :3, None])[..., 0] + base[:, None, :, 3]
    axis = (rot @ lines[..., 3:, None])[..., 0]
    return np.concatenate([point, axis], -1)


def _times(times, recording, n: int) -> np.ndarray:
    if times is not None and len(times) == n:
        return np.asarray(times, float)
    if recording is not None and recording.time is not None and len(recording.time) == n:
        return np.asarray(recording.time, float)
    return np.arange(n, dtype=float)


def _size(poses: np.ndarray) -> float:
    points = poses[..., 3].reshape(-1, 3)  # (F, B, 3, 4) → every body position
    points = points[np.isfinite(points).all(1)]
    if len(points) == 0:
        return 1.0
    return max(float(np.ptp(points, axis=0).max()), 0.05)


def _measurements(recording, trackers, identified, start, q, base, keep, predict) -> dict:
    """Measured, predicted (identified and start) positions of the tracked bodies."""
    names = list(trackers)
    if not names:
        return {"tracked": [], "measured": "", "predicted": "", "predicted_start": ""}
    measured = np.stack(
        [
            recording.poses[b][keep][:, :3, 3]
            if b in recording.poses
            else recording.points[b][keep]
            for b in names
        ],
        1,
    )
    frames = [trackers[b] for b in names]
    with torch.no_grad():
        world = identified.forward_affine(q, frames=frames + names)
        pred = np.stack([_np_compose(base, world[f].double().numpy())[..., 3] for f in frames], 1)
        before = np.full_like(pred, np.nan)
        if start is not None:
            start_world = start.forward_affine(
                q.to(start.dtype), frames=[b for b in names if b in start.frame_names]
            )
            for i, (body, frame) in enumerate(zip(names, frames, strict=True)):
                if body not in start_world:
                    continue
                offset = _np_compose(_invert(world[body].double().numpy()), world[frame].numpy())
                placed = _np_compose(base, _np_compose(start_world[body].double().numpy(), offset))
                before[:, i] = placed[..., 3]
    if not predict:
        pred, before = np.full_like(pred, np.nan), np.full_like(before, np.nan)
    residual = 1e3 * np.linalg.norm(measured - pred, axis=-1)
    finite = residual[np.isfinite(residual)]
    return {
        "tracked": [
            {"name": b, "point": b not in recording.poses, "rms_mm": _rms(residual[:, i])}
            for i, b in enumerate(names)
        ],
        "measured": pack(measured),
        "predicted": pack(pred),
        "predicted_start": pack(before),
        "residual_mm": pack(residual),
        "residual_max_mm": float(finite.max()) if len(finite) else 0.0,
    }


def _rms(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(math.sqrt(np.mean(values**2))) if len(values) else None
