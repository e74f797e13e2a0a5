"""Identified joints against a known truth (``kinid evaluate``).

For each joint present in both files and each side (parent, child) whose frame is the same in both
and which no other joint separates from its frame (``joints_to_parent`` / ``joints_to_child`` is 0:
the gauge-free entries), the **axis error** is the angle between the axes, sign-free (degrees),
and the **line error** is the distance from the true point to the identified axis line (mm; the
distance between the points for joints without an axis).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["compare_joints", "summary"]


def _side_error(truth: dict, found: dict, side: str) -> dict | None:
    frame = truth.get(f"{side}_frame")
    if frame is None or found.get(f"{side}_frame") != frame:
        return None
    if truth.get(f"joints_to_{side}", 0) != 0:
        return None
    point = np.asarray(truth[f"point_in_{side}"], float)
    on_line = np.asarray(found[f"point_in_{side}"], float)
    axis_t, axis_f = truth.get(f"axis_in_{side}"), found.get(f"axis_in_{side}")
    offset = point - on_line
    if axis_t is None or axis_f is None:
        return {"frame": frame, "axis_deg": None, "line_mm": 1e3 * float(np.linalg.norm(offset))}
    a, b = np.asarray(axis_t, float), np.asarray(axis_f, float)
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    angle = math.degrees(math.acos(min(1.0, abs(float(a @ b)))))
    line = 1e3 * float(np.linalg.norm(offset - (offset @ b) * b))
    return {"frame": frame, "axis_deg": angle, "line_mm": line}


def compare_joints(report: dict, truth: dict) -> dict[str, dict]:
    """Per joint and side: ``{"parent": {...} | None, "child": {...} | None}``.

    Args:
        report: A ``report.json`` (or just its ``joints``) of an identification.
        truth: A ``truth.json`` from ``kinid simulate`` (same joint format).
    """
    found_joints = report.get("joints", report)
    true_joints = truth.get("joints", truth)
    out = {}
    for name, true_entry in true_joints.items():
        if name not in found_joints:
            continue
        out[name] = {
            side: _side_error(true_entry, found_joints[name], side) for side in ("parent", "child")
        }
    return out


def summary(errors: dict[str, dict]) -> dict:
    """Largest and mean axis and line errors over the evaluated entries, and their count."""
    axes = [
        e["axis_deg"]
        for j in errors.values()
        for e in j.values()
        if e and e["axis_deg"] is not None
    ]
    lines = [e["line_mm"] for j in errors.values() for e in j.values() if e]
    return {
        "entries": len(lines),
        "max_axis_deg": max(axes) if axes else None,
        "mean_axis_deg": float(np.mean(axes)) if axes else None,
        "max_line_mm": max(lines) if lines else None,
        "mean_line_mm": float(np.mean(lines)) if lines else None,
    }
