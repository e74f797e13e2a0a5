"""Identified joints against a known truth (``kinid evaluate``).

For each joint present in both files, each of its lines (``axes_in_<side>``/``points_in_<side>`` of
``report.json``; a report without them counts its one ``axis_in_<side>``/``point_in_<side>``) and
each side (parent, child) whose frame is the same in both and which no other motion separates from
its frame, the **axis error** is the angle between the axes, sign-free (degrees), and the **line
error** is the distance from the true point to the identified axis line (mm; the distance between
the points for a line without an axis, a ball's centre; None for a point that is a gauge in the
plane, :attr:`kinid.JointLine.point_gauge`, whose report gives no point; neither for a line
whose direction is a gauge, :attr:`kinid.JointLine.direction_gauge`). No other motion separates
a line from a side when no joint lies between the joint and that side's frame (``joints_to_parent``
/ ``joints_to_child`` is 0: the gauge-free entries) and, for the lines of a multi-DOF joint (listed
from the parent outwards), no other line of the joint lies between: line ``k`` of ``n`` counts in
the parent frame when ``k = 0`` and in the child frame when ``k = n - 1``. In a calibration whose
joint readings cover every coordinate (``report.json``'s ``joint_readings``) no joint's angle is
free, so the lines at the raw zero are gauge-free on every side: all of them count (the truth must
then be given at the raw zero too, as :func:`kinid.tools.calibration_sim.simulate_calibration` gives
it).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

__all__ = ["compare_joints", "summary", "rows"]


def _lines(entry: dict, side: str) -> list[tuple[list | None, list]]:
    """``(axis, point)`` per line of a joint entry on ``side``."""
    axes, points = entry.get(f"axes_in_{side}"), entry.get(f"points_in_{side}")
    if axes is not None and points is not None and len(axes) == len(points) and axes:
        return list(zip(axes, points, strict=True))
    return [(entry.get(f"axis_in_{side}"), entry[f"point_in_{side}"])]


def _line_error(axis_t, point_t, axis_f, point_f) -> dict:
    if point_t is None or point_f is None:  # a point that is a gauge in the plane: axis only
        return {"axis_deg": _axis_error(axis_t, axis_f), "line_mm": None}
    point = np.asarray(point_t, float)
    on_line = np.asarray(point_f, float)
    offset = point - on_line
    if axis_t is None or axis_f is None:
        return {"axis_deg": None, "line_mm": 1e3 * float(np.linalg.norm(offset))}
    b = np.asarray(axis_f, float) / np.linalg.norm(axis_f)
    line = 1e3 * float(np.linalg.norm(offset - (offset @ b) * b))
    return {"axis_deg": _axis_error(axis_t, axis_f), "line_mm": line}


def _axis_error(axis_t, axis_f) -> float | None:
    """The sign-free angle between two axes in degrees, None when either is missing."""
    if axis_t is None or axis_f is None:
        return None
    a, b = np.asarray(axis_t, float), np.asarray(axis_f, float)
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    return math.degrees(math.acos(min(1.0, abs(float(a @ b)))))


def _side_error(truth: dict, found: dict, side: str, every_line: bool = False) -> dict | None:
    """``{"frame", "axis_deg", "line_mm", "n_lines", "lines"}`` or None when nothing counts.

    ``lines`` holds ``{"line", "axis_deg", "line_mm"}`` of the one counted line of the joint's
    ``n_lines`` (the first on the parent side, the last on the child side); the top-level
    errors are its errors.
    """
    frame = truth.get(f"{side}_frame")
    if frame is None or found.get(f"{side}_frame") != frame:
        return None
    if truth.get(f"joints_to_{side}", 0) != 0 and not every_line:
        return None
    true_lines, found_lines = _lines(truth, side), _lines(found, side)
    if len(true_lines) != len(found_lines):
        return None
    n = len(true_lines)
    k = 0 if side == "parent" else n - 1
    (axis_t, point_t), (axis_f, point_f) = true_lines[k], found_lines[k]
    if (found.get("direction_gauges") or [False] * n)[k]:
        error = {"line": k, "axis_deg": None, "line_mm": None}  # a gauge: nothing to compare
    else:
        error = {"line": k, **_line_error(axis_t, point_t, axis_f, point_f)}
    return {
        "frame": frame,
        "axis_deg": error["axis_deg"],
        "line_mm": error["line_mm"],
        "n_lines": n,
        "lines": [error],
    }


def compare_joints(report: dict, truth: dict) -> dict[str, dict]:
    """Per joint and side: ``{"parent": {...} | None, "child": {...} | None}``.

    Args:
        report: A ``report.json`` (or just its ``joints``) of an identification.
        truth: A ``truth.json`` from ``kinid simulate`` (same joint format).
    """
    found_joints = report.get("joints", report)
    true_joints = truth.get("joints", truth)
    readings = (report.get("joint_readings") or {}).get("coordinates") or {}
    names = (report.get("model") or {}).get("joint_names") or []
    every_line = bool(names) and set(names) <= set(readings)
    out = {}
    for name, true_entry in true_joints.items():
        if name not in found_joints:
            continue
        out[name] = {
            side: _side_error(true_entry, found_joints[name], side, every_line)
            for side in ("parent", "child")
        }
    return out


def rows(errors: dict[str, dict]) -> Iterator[tuple[str, str, str, float | None, float]]:
    """``(label, side, frame, axis_deg, line_mm)`` per evaluated line, for a table.

    The label is the joint's name, ``name[k]`` for line ``k`` of a joint with several lines.
    """
    for name, sides in errors.items():
        for side, entry in sides.items():
            if entry is None:
                continue
            for line in entry["lines"]:
                label = f"{name}[{line['line']}]" if entry["n_lines"] > 1 else name
                yield label, side, entry["frame"], line["axis_deg"], line["line_mm"]


def summary(errors: dict[str, dict]) -> dict:
    """Largest and mean axis and line errors over the evaluated lines, and their count."""
    evaluated = [x for j in errors.values() for e in j.values() if e for x in e["lines"]]
    axes = [x["axis_deg"] for x in evaluated if x["axis_deg"] is not None]
    lines = [x["line_mm"] for x in evaluated if x["line_mm"] is not None]
    return {
        "entries": len(evaluated),
        "max_axis_deg": max(axes) if axes else None,
        "mean_axis_deg": float(np.mean(axes)) if axes else None,
        "max_line_mm": max(lines) if lines else None,
        "mean_line_mm": float(np.mean(lines)) if lines else None,
    }
