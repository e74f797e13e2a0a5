"""The terminal summary of an identification run: fit, joints, refinement, files written.

:func:`summary_lines` turns a run's report into the lines ``kinid identify`` prints at the end.
"""

from __future__ import annotations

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
        the refinement gave them, and a warning for a poorly identifiable joint), the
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
        lines.append("  " + "  |  ".join(_joint_parts(name, joint)))
        verdict = joint.get("identifiability", "")
        if verdict.startswith(("poorly", "not determined")):
            lines.append(f"    warning: {name} is {verdict}")
    lines += _readings_lines(report.get("joint_readings"))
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


def _readings_lines(readings: Mapping | None) -> list[str]:
    """Each joint reading's offset with its std, whether the data fix it, where it went."""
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
        std = entry.get(f"offset_std_{unit}")
        if std is not None:
            text += f" ± {std:.2g}"
        text += f" {unit}"
        if entry.get("scale_std") is not None:
            text += f", scale {entry['scale']:.6f} ± {entry['scale_std']:.2g}"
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
        if f"point_in_{side}_mm" in std:
            axis_std = std.get(f"axis_in_{side}_deg")
            error = (f" ± {axis_std:.3f}° / " if axis_std is not None else " ± ") + (
                f"{std[f'point_in_{side}_mm']:.3f} mm"
            )
        parts.append(f"in {frame}: {axis_text}point ({point_text}) mm{error}")
    return parts
