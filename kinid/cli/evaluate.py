"""``kinid evaluate``: joint errors of an identified model against a known truth."""

from __future__ import annotations

import json
from pathlib import Path

import click

__all__ = ["evaluate"]


@click.command()
@click.option(
    "--report",
    "report_path",
    required=True,
    type=click.Path(path_type=Path),
    help="report.json of kinid identify (or its output directory).",
)
@click.option(
    "--truth",
    "truth_path",
    required=True,
    type=click.Path(path_type=Path),
    help="truth.json of kinid simulate.",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def evaluate(report_path: Path, truth_path: Path, as_json: bool) -> None:
    """Axis (deg) and line (mm) errors of identified joints against a known truth."""
    from kinid.errors import DataError
    from kinid.tools.evaluate import compare_joints, rows, summary

    if report_path.is_dir():
        report_path = report_path / "report.json"
    loaded = []
    for path in (report_path, truth_path):
        try:
            loaded.append(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise DataError(f"cannot read JSON: {exc}", path=path) from exc
    errors = compare_joints(*loaded)
    total = summary(errors)
    if not errors or total["entries"] == 0:
        report_joints, truth_joints = (
            sorted((data.get("joints") or {}) if isinstance(data, dict) else []) for data in loaded
        )
        raise DataError(
            "nothing to compare: no joint of the report is in the truth with a gauge-free entry "
            f"(report joints: {', '.join(report_joints) or '(none)'}; truth joints: "
            f"{', '.join(truth_joints) or '(none)'})",
            path=truth_path,
        )
    if as_json:
        click.echo(json.dumps({"joints": errors, "summary": total}, indent=2))
        return
    table = list(rows(errors))
    width = max([len(row[0]) for row in table] + [5])
    click.echo(f"{'joint':<{width}}  side    frame            axis (deg)  line (mm)")
    for label, side, frame, axis_deg, line_mm in table:
        axis = "-" if axis_deg is None else f"{axis_deg:.4f}"
        line = "gauge" if line_mm is None else f"{line_mm:.4f}"  # a point free in the plane
        click.echo(f"{label:<{width}}  {side:<6}  {frame:<15}  {axis:>10}  {line:>9}")
    axis_text = (
        ""
        if total["max_axis_deg"] is None
        else f"axis error max {total['max_axis_deg']:.4f}° mean {total['mean_axis_deg']:.4f}°, "
    )
    line_text = (
        "no line error (every point a gauge)"
        if total["max_line_mm"] is None
        else f"line error max {total['max_line_mm']:.4f} mm mean {total['mean_line_mm']:.4f} mm"
    )
    click.echo(f"{total['entries']} entries: {axis_text}{line_text}")
