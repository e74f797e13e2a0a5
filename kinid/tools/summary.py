"""The terminal summary of an identification run: fit, joints, refinement, files written.

:func:`summary_lines` turns a run's report into the lines ``kinid identify`` prints at the end.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path

__all__ = ["summary_lines"]


def summary_lines(report: Mapping, seconds: float, out: Path, files: Iterable[str]) -> list[str]:
    """The summary of a finished run, one string per line (no trailing newlines).

    Args:
        report: The run's report (``report.json``'s content).
        seconds: The run's total time.
        out: The run's output directory.
        files: The names of the files in ``out`` (listed sorted).

    Returns:
        Fit metrics, one line per joint (axis and point in each frame, with standard errors when
        the refinement gave them, and a warning for a poorly identifiable joint; a joint with
        several lines, a header and one line per line of it), the
        refinement's outcome, the seconds each stage took and the files written.
    """
    nan = float("nan")
    m = report["metrics"]
    lines = [
        f"val_mse {m.get('val_mse', nan):.3g} (train {m.get('train_mse', nan):.3g})"
        f"  val position RMSE {m.get('val_pos_rmse_mm', nan):.3f} mm"
        f"  rotation RMSE {m.get('val_rot_rmse_deg', nan):.3f}°"
        f"  [{report['training']['stop_reason']}, {seconds:.1f} s]"
    ]
    if "val_ik_pos_rmse_mm" in m:
        lines.append(
            f"model fit on the validation frames, angles by IK: {m['val_ik_pos_rmse_mm']:.3f} mm"
            f"  {m['val_ik_rot_rmse_deg']:.3f}°  (val_mse {m['val_ik_mse']:.3g})"
        )
    for name, joint in report["joints"].items():
        if _line_count(joint) > 1:
            lines += _multi_line_rows(name, joint)
        else:
            lines.append("  " + "  |  ".join(_joint_parts(name, joint)))
        verdict = joint.get("identifiability", "")
        if verdict.startswith(("poorly", "not determined")):
            lines.append(f"    warning: {name} is {verdict}")
    lines += _left_out_lines(report.get("data") or {})
    lines += _readings_lines(report.get("joint_readings"))
    lines += _time_offset_lines(report.get("time_offsets"))
    refinement = report.get("refinement")
    if refinement:
        outliers = refinement.get("outlier_frames", {}).get("count", 0)
        state = (
            "converged" if refinement["converged"] else "NOT converged (raise --refine-iterations)"
        )
        rescued = refinement.get("rescued_frames", 0)
        taken_back = f"; {rescued} frames with lost angles taken back" if rescued else ""
        lines.append(
            f"refinement: {refinement['iterations']} iterations, {state}, on "
            f"{refinement['frames']} frames; {outliers} outlier frames left out{taken_back}"
        )
    exploration = report.get("exploration")
    if exploration:
        lines.append(_exploration_line(exploration))
    timing = {k: v for k, v in report.get("timing", {}).items() if k != "total"}
    if timing:
        lines.append(
            f"time: {seconds:.1f} s: " + ", ".join(f"{k} {v:.1f} s" for k, v in timing.items())
        )
    lines.append(f"wrote {out}/: " + ", ".join(sorted(files)))
    return lines


def _left_out_lines(data: Mapping) -> list[str]:
    """One line each for the joint readings and the tf frames the run left out, naming them."""
    lines = []
    readings = data.get("readings_left_out") or {}
    if readings:
        lines.append(
            "joint readings left out (not coordinates of the model): "
            + ", ".join(f"{name} ({why})" for name, why in readings.items())
        )
    frames = data.get("tf_frames_left_out") or {}
    if frames:
        lines.append(
            "tf frames left out (posed outside the instrument's frame): "
            + ", ".join(f"{name} (in {parent})" for name, parent in frames.items())
        )
    return lines


def _std_text(entry: Mapping, key: str) -> str:
    """`` ± std`` of ``entry[key]``: ``± inf`` where it is infinite (``null`` in a report file)."""
    if key not in entry:
        return ""
    std = entry[key]
    return " ± inf" if std is None or math.isinf(std) else f" ± {std:.2g}"


def _readings_lines(readings: Mapping | None) -> list[str]:
    """Each joint reading's offset with its std, whether the data fix it, where it went.

    Then each read mimic follower's RMS disagreement with its leader's reading.
    """
    if not readings:
        return []
    lines = [
        f"joint readings, q = scale * reading + offset; the data determine "
        f"{readings['base_parameters']} combinations of the {readings['parameters']} "
        f"parameters ({readings['gauge']}):"
    ]
    for name, entry in readings["coordinates"].items():
        unit = "deg" if "offset_deg" in entry else "mm"
        text = f"  {name}: offset {entry[f'offset_{unit}']:+.4f}"
        text += _std_text(entry, f"offset_std_{unit}") + f" {unit}"
        if "scale_std" in entry:
            text += f", scale {entry['scale']:.6f}" + _std_text(entry, "scale_std")
        if entry.get("constant"):
            text += "; reading constant over the recording"
        if entry.get("offset_not_determined"):
            text += f"; not determined: {entry['offset_not_determined']}"
        if entry.get("offset_gauge_dependent"):
            text += "; gauge-dependent, trades with " + (
                ", ".join(entry.get("offset_trades_with", [])) or "other parameters"
            )
        if entry.get("folded"):
            text += (
                f"; folded into the joint origin (moved {entry['origin_moved_mm']:.3f} mm, "
                f"turned {entry['origin_turned_deg']:.4f}°)"
            )
        elif entry.get("reason"):
            text += f"; not folded: {entry['reason']}"
        lines.append(text)
    for name, check in (readings.get("mimic_checks") or {}).items():
        unit = "deg" if "rms_deg" in check else "mm"
        rms = check[f"rms_{unit}"]
        agreement = (
            "no frame with both read"
            if rms is None
            else f"RMS {rms:.4g} {unit} over {check['frames']} frames"
        )
        lines.append(
            f"  mimic check: {name} reading vs {check['multiplier']:g} * {check['leader']} "
            f"reading + {check['offset']:g}: {agreement}"
        )
    return lines


def _exploration_line(exploration: Mapping) -> str:
    """How many starts and distinct optima the exploration found, what it kept, by how much."""
    count = exploration["distinct_optima"]
    text = (
        f"exploration: {exploration['starts']} starts, {count} distinct "
        f"optim{'um' if count == 1 else 'a'}; kept {exploration['kept']}"
    )
    others = [o for o in exploration["optima"] if not o["same_as_kept"]]
    if others:
        nearest = min(others, key=lambda o: o["delta_chi2"])
        text += f" (next: {nearest['start']}, Δχ² {nearest['delta_chi2']:.3g} worse)"
    return text


def _joint_parts(name: str, joint: Mapping) -> list[str]:
    """A joint's name and type, then its axis and point (mm) in each of its frames."""
    parts = [f"{name} ({joint['type']})"]
    for side in ("parent", "child"):
        frame = joint[f"{side}_frame"]
        if frame is None:
            continue
        axis = joint[f"axis_in_{side}"]
        point = joint[f"point_in_{side}"]
        axis_text = "" if axis is None else "axis " + " ".join(f"{v:+.4f}" for v in axis) + " "
        point_text = " ".join(f"{1e3 * v:+.2f}" for v in point)
        std = joint.get("std", {})
        error = ""
        if f"point_in_{side}_mm" in std:  # report.json writes an infinite std as null
            axis_std = std.get(f"axis_in_{side}_deg", math.inf)
            error = (" ± " if axis is None else f" ± {_std(axis_std, '°')} / ") + _std(
                std[f"point_in_{side}_mm"], " mm"
            )
        parts.append(f"in {frame}: {axis_text}point ({point_text}) mm{error}")
    return parts


def _std(value: float | None, unit: str) -> str:
    """A standard error as the summary prints it; ``inf`` for an infinite one (JSON's null)."""
    return "inf" + unit if value is None or math.isinf(value) else f"{value:.3f}{unit}"


def _line_count(joint: Mapping) -> int:
    return max(len(joint.get(f"axes_in_{side}") or ()) for side in ("parent", "child"))


def _at(entry: Mapping, key: str, k: int):
    """Item ``k`` of the list ``entry[key]``, None when there is no such list or item."""
    values = entry.get(key) or ()
    return values[k] if k < len(values) else None


def _vector(values) -> str:
    return " ".join(f"{v:+.4f}" for v in values)


def _line_text(joint: Mapping, side: str, k: int, n: int) -> str:
    """Line ``k`` of ``n`` of a joint in its ``side`` frame, with its std and what it assumes."""
    std = joint.get("std", {})
    axis, point = _at(joint, f"axes_in_{side}", k), _at(joint, f"points_in_{side}", k)
    axis_std, point_std = _at(std, f"axes_in_{side}_deg", k), _at(std, f"points_in_{side}_mm", k)
    sliding = _at(joint, "line_kinds", k) == "translation"
    text = f"in {joint[f'{side}_frame']}: "
    if axis is not None:
        text += ("direction " if sliding else "axis ") + _vector(axis)
        if _at(joint, "direction_gauges", k):
            text += " (a gauge)"
        elif axis_std is not None:
            text += f" ± {axis_std:.3f}°"
    if sliding:
        pass  # a slide's motion does not depend on where its line is
    elif _at(joint, "point_gauges", k) == "plane" or point is None:
        text += ", point: a gauge in the plane"
    else:
        text += f" point ({' '.join(f'{1e3 * v:+.2f}' for v in point)}) mm"
        text += "" if point_std is None else f" ± {point_std:.3f} mm"
    others = range(k) if side == "parent" else range(k + 1, n)
    if len(others):
        text += (
            f" (lines {others[0]}-{others[-1]} at 0)"
            if len(others) > 1
            else (f" (line {others[0]} at 0)")
        )
    return text


def _multi_line_rows(name: str, joint: Mapping) -> list[str]:
    """A multi-DOF joint: a header, then each of its lines in each of its frames.

    Line ``k`` of ``n`` is free of the joint's own other coordinates in the parent frame when
    ``k = 0`` and in the child frame when ``k = n - 1``; elsewhere it is shown with the lines
    between at their zero, as ``report.json`` gives it.
    """
    n = _line_count(joint)
    out = [f"  {name} ({joint['type']}): {n} lines, from the parent outwards"]
    for k in range(n):
        parts = [
            _line_text(joint, side, k, n)
            for side in ("parent", "child")
            if joint.get(f"{side}_frame") is not None and joint.get(f"axes_in_{side}")
        ]
        kind = _at(joint, "line_kinds", k)
        label = f"    [{k}]" + (f" {kind}" if kind else "")
        out.append(label + "  " + "  |  ".join(parts))
    return out


def _time_offset_lines(offsets: Mapping | None) -> list[str]:
    """Each stream of joint readings' estimated time offset to the instrument, with its std."""
    if not offsets:
        return []
    parts = []
    for stream, entry in offsets.items():
        std = entry.get("std_ms")
        text = f"{stream} {entry['offset_ms']:+.2f}"
        text += "" if std is None else f" ± {std:.2g}"
        parts.append(text + " ms")
    return [
        "time offset of the joint readings (reading at frame time + offset): " + ", ".join(parts)
    ]
