"""The tables of ``report.html``: joints, metrics, calibration offsets, exploration, figures.

Every cell is escaped with :func:`html.escape`: names and texts come from users' files.
"""

from __future__ import annotations

import html
import json
import math

from kinid.view.scene import verdict_class

__all__ = ["report_sections"]


def _e(value) -> str:
    return html.escape(str(value))


def _num(value, digits: int = 3) -> str:
    if isinstance(value, bool) or value is None:
        return "" if value is None else _e(value)
    if isinstance(value, (int, float)):
        if isinstance(value, float) and not math.isfinite(value):
            return "nan"
        return f"{value:.{digits}g}" if isinstance(value, float) else str(value)
    return _e(value)


def _vec(values, scale: float = 1.0, digits: int = 4) -> str:
    if not isinstance(values, list):
        return ""
    return "(" + ", ".join(f"{scale * float(v):.{digits}g}" for v in values) + ")"


def _table(header: list[str], rows: list[list[str]], numeric: set[int] = frozenset()) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join(
        "<tr>"
        + "".join(
            f'<td class="num">{c}</td>' if i in numeric else f"<td>{c}</td>"
            for i, c in enumerate(row)
        )
        + "</tr>"
        for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _joints(report: dict) -> str:
    rows = []
    for name, entry in (report.get("joints") or {}).items():
        std = entry.get("std") or {}
        verdict = entry.get("identifiability") or ""
        rows.append(
            [
                _e(name),
                _e(entry.get("type", "")),
                _e(entry.get("parent_frame", "")),
                _vec(entry.get("axis_in_parent")),
                _vec(entry.get("point_in_parent"), 1e3, 5),
                _num(std.get("axis_in_parent_deg")),
                _num(std.get("point_in_parent_mm")),
                _num(entry.get("range_of_motion_deg")),
                f'<span class="{verdict_class(verdict)}">{_e(verdict)}</span>',
            ]
        )
    header = [
        "joint",
        "type",
        "frame",
        "axis",
        "point (mm)",
        "axis std (°)",
        "line std (mm)",
        "range (°)",
        "verdict (causes)",
    ]
    return "<h2>Joints</h2>" + _table(header, rows, {5, 6, 7}) if rows else ""


def _metrics(report: dict) -> str:
    metrics, start = report.get("metrics") or {}, report.get("start_metrics") or {}
    names = [k for k, v in metrics.items() if not isinstance(v, dict)]
    rows = [[_e(k), _num(start.get(k), 4), _num(metrics.get(k), 4)] for k in names]
    per_body = metrics.get("per_body") or {}
    body_rows = [
        [_e(body), _e(split), _num(v.get("pos_rmse_mm"), 4), _num(v.get("rot_rmse_deg"), 4)]
        for body, splits in per_body.items()
        for split, v in (splits or {}).items()
        if isinstance(v, dict)
    ]
    out = "<h2>Metrics</h2>" + _table(["metric", "start", "identified"], rows, {1, 2})
    if body_rows:
        out += _table(
            ["body", "split", "position RMSE (mm)", "rotation RMSE (°)"], body_rows, {2, 3}
        )
    refinement = report.get("refinement") or {}
    if refinement:
        outliers = (refinement.get("outlier_frames") or {}).get("count", 0)
        out += (
            f"<p>Refinement: {_e(refinement.get('iterations', ''))} iterations, converged "
            f"{_e(refinement.get('converged', ''))}; {_e(outliers)} outlier frames left out, "
            f"{_e(refinement.get('rescued_frames', 0))} frames with lost angles taken back.</p>"
        )
    return out


def _calibration(report: dict) -> str:
    out = ""
    readings = (report.get("joint_readings") or {}).get("coordinates") or {}
    if readings:
        rows = [
            [
                _e(name),
                _num(v.get("offset_deg"), 4),
                _num(v.get("offset_std_deg"), 3),
                _num(v.get("scale"), 6),
                _e("yes" if v.get("folded") else "no"),
                _num(v.get("origin_moved_mm"), 3),
                _num(v.get("origin_turned_deg"), 3),
                _e(", ".join(v.get("offset_trades_with") or [])),
            ]
            for name, v in readings.items()
        ]
        header = [
            "reading",
            "offset (°)",
            "std (°)",
            "scale",
            "folded",
            "origin moved (mm)",
            "turned (°)",
            "trades with",
        ]
        out += "<h2>Calibration: joint reading offsets</h2>" + _table(header, rows, {1, 2, 3, 5, 6})
    trackers = report.get("tracker_offsets") or {}
    if trackers:
        rows = [
            [_e(body), _vec(v.get("pos"), 1e3, 5), _vec(v.get("quat"), 1.0, 5)]
            for body, v in trackers.items()
            if isinstance(v, dict)
        ]
        out += "<h2>Tracker offsets</h2>" + _table(
            ["body", "position (mm)", "quaternion (w x y z)"], rows
        )
    return out


def _exploration(report: dict) -> str:
    exploration = report.get("exploration")
    if exploration is None:
        return "<h2>Exploration</h2><p>No exploration of other optima in this run.</p>"
    text = json.dumps(exploration, indent=1, default=str)
    if len(text) > 20000:
        text = text[:20000] + "\n..."
    return f"<h2>Exploration</h2><pre>{_e(text)}</pre>"


def _figures(figures: dict[str, str | None]) -> str:
    out = ""
    for caption, uri in figures.items():
        if uri:
            out += (
                f'<figure><img src="{uri}" alt="{_e(caption)}">'
                f"<figcaption>{_e(caption)}</figcaption></figure>"
            )
    return "<h2>Figures</h2>" + out if out else ""


def report_sections(report: dict, figures: dict[str, str | None], notes: list[str]) -> str:
    """The report's HTML below the viewer.

    Args:
        report: ``report.json``'s content.
        figures: Caption → ``data:`` URI (None: left out).
        notes: One-line notes shown first (what could not be drawn, and why).
    """
    data = report.get("data") or {}
    model = report.get("model") or {}
    head = (
        f"<p>Model {_e(model.get('source', ''))} ({_e(model.get('dof', ''))} DOF), data "
        f"{_e(data.get('source', ''))}: {_e(data.get('frames', ''))} frames, bodies "
        f"{_e(', '.join(map(str, data.get('bodies') or [])))}; anchor {_e(data.get('anchor'))}."
        "</p>"
    )
    head += "".join(f'<p class="kv-warn">{_e(n)}</p>' for n in notes)
    return (
        head
        + _joints(report)
        + _metrics(report)
        + _calibration(report)
        + _exploration(report)
        + _figures(figures)
    )
