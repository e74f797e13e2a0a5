"""Why a joint is, or is not, determined by the data: range of motion, nearby axes, verdicts.

The report stage adds to each joint of ``report.json`` its range of motion in the encoded angles
and the nearest other axis between the same tracked bodies (:func:`diagnose`), and, from the
refinement's standard errors, a one-line verdict (:func:`identifiability`).
"""

from __future__ import annotations

import math

import numpy as np

from kinid.model.kinematic_model import KinematicModel

__all__ = [
    "NEAR_PARALLEL_DEG",
    "POORLY_DETERMINED_DEG",
    "POORLY_DETERMINED_MM",
    "SMALL_MOTION_DEG",
    "diagnose",
    "identifiability",
]

POORLY_DETERMINED_DEG = 2.0
"""Axis standard error above which a joint is reported as poorly determined by the data."""
POORLY_DETERMINED_MM = 5.0
"""Line standard error above which a joint is reported as poorly determined by the data."""
SMALL_MOTION_DEG = 10.0
"""Range of motion below which a poorly determined hinge is said to move too little."""
STILL_DEG = 1e-3
STILL_MM = 1e-3
"""A joint that moves less than this (degrees, mm) in the recording does not move at all."""
NEAR_PARALLEL_DEG = 10.0
"""Angle below which two axes between the same tracked bodies count as near-parallel."""


def diagnose(model: KinematicModel, angles: np.ndarray | None, joints: dict) -> None:
    """Add each joint's range of motion and its nearest other axis on the same path.

    Args:
        model: The identified model.
        angles: ``(m, n_dof)`` encoded angles of every frame (NaN where not encodable), or None.
        joints: The report's joint entries
        (:func:`kinid.identify.uncertainty.joint_geometry.joint_geometry`),
            updated in place with ``range_of_motion_deg`` and ``nearest_axis``.
    """
    for name, entry in joints.items():
        module = model.joint(name)
        columns = model.joint_columns(name)
        mimic = model.mimic_of(name)
        gain = 1.0
        if mimic is not None:  # a follower moves as its leader does, scaled
            columns, gain = model.joint_columns(mimic[0]), abs(mimic[1])
        if angles is not None and len(columns) == 1 and module.ndof == 1:
            values = angles[:, columns[0]]
            values = gain * values[np.isfinite(values)]
            if values.size:
                spread = float(values.max() - values.min())
                if module.angular:
                    entry["range_of_motion_deg"] = float(np.degrees(spread))
                else:
                    entry["range_of_motion_mm"] = 1e3 * spread
        nearest = None
        for other, candidate in joints.items():
            same_path = (candidate["parent_frame"], candidate["child_frame"]) == (
                entry["parent_frame"],
                entry["child_frame"],
            )
            if other == name or not same_path or candidate["axis_in_parent"] is None:
                continue
            if entry["axis_in_parent"] is None:
                continue
            cos = abs(float(np.dot(entry["axis_in_parent"], candidate["axis_in_parent"])))
            angle = float(np.degrees(np.arccos(min(1.0, cos))))
            if nearest is None or angle < nearest["angle_deg"]:
                nearest = {"joint": other, "angle_deg": angle}
        if nearest is not None:
            entry["nearest_axis"] = nearest


def _best_side_per_line(std: dict, kind: str) -> list[float]:
    """Per line of the joint, the smaller std of its two sides (``kind``: axis or point).

    A joint is as well determined as its worst line, and a line as its better side.
    """
    many, unit = ("axes", "deg") if kind == "axis" else ("points", "mm")
    sides = [std.get(f"{many}_in_{side}_{unit}") for side in ("parent", "child")]
    if all(values is None for values in sides):  # first lines only (a report without lists)
        sides = [[std.get(f"{kind}_in_{side}_{unit}")] for side in ("parent", "child")]
    sides = [[v for v in values if v is not None] for values in sides if values]
    count = max((len(values) for values in sides), default=0)
    return [min(values[k] for values in sides if k < len(values)) for k in range(count)]


def identifiability(std: dict, entry: dict | None = None, ambiguity: str | None = None) -> str:
    """``well determined`` or a short reason why the data does not pin the joint down.

    Args:
        std: The joint's standard errors.
        entry: Its report entry, with ``range_of_motion_deg`` and ``nearest_axis`` when known,
            which name the likely cause.
        ambiguity: Why another optimum that fits as well puts the joint elsewhere
            (:mod:`kinid.identify.start.explore`); the joint is then poorly determined for that
            cause.
    """
    reasons = []
    axis, line = _best_side_per_line(std, "axis"), _best_side_per_line(std, "point")
    if any(math.isinf(v) for v in axis + line):
        entry = entry or {}
        degrees, mm = entry.get("range_of_motion_deg"), entry.get("range_of_motion_mm")
        if (degrees is not None and degrees < STILL_DEG) or (mm is not None and mm < STILL_MM):
            return "not determined by the data: it does not move in the recording"
        return (
            "not determined by the data: the fit is the same along a direction that moves it "
            "(a redundant joint, or more joints than the tracked poses can separate)"
        )
    if axis and max(axis) > POORLY_DETERMINED_DEG:
        reasons.append(f"axis std {max(axis):.1g}° > {POORLY_DETERMINED_DEG:g}°")
    if line and max(line) > POORLY_DETERMINED_MM:
        reasons.append(f"line std {max(line):.2g} mm > {POORLY_DETERMINED_MM:g} mm")
    if not reasons and ambiguity is None:
        return "well determined"
    entry = entry or {}
    causes = [] if ambiguity is None else [ambiguity]
    motion = entry.get("range_of_motion_deg")
    if motion is not None and motion < SMALL_MOTION_DEG:
        causes.append(f"it moves only {motion:.2g}° in the data")
    nearest = entry.get("nearest_axis")
    if nearest is not None and nearest["angle_deg"] < NEAR_PARALLEL_DEG:
        causes.append(f"its axis is {nearest['angle_deg']:.2g}° from {nearest['joint']}'s")
    if not causes:
        causes.append("too little motion, or redundant with another joint")
    if not reasons:
        return "poorly determined: " + "; ".join(causes)
    return "poorly determined: " + ", ".join(reasons) + " (" + "; ".join(causes) + ")"
