"""``index.html`` of a ``kinid compare`` grid: its tables, its figures, a link to every run.

The page sits in the grid's directory beside ``table.csv`` and the PNGs and links to them and to
each run's ``report.html`` by relative paths, so the directory can be moved or shared whole.
"""

from __future__ import annotations

import csv
import html
import os
from collections.abc import Sequence
from pathlib import Path

from kinid.atomic import atomic_write_text
from kinid.view.page import CSS

__all__ = ["write_grid_index"]


def _csv_table(path: Path) -> str:
    if not path.is_file():
        return ""
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return ""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows[1:]
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _link(target: Path, base: Path) -> str:
    return html.escape(Path(os.path.relpath(target, base)).as_posix(), quote=True)


def write_grid_index(out: str | Path, tasks: Sequence) -> Path:
    """Write ``out/index.html`` for the grid's ``tasks`` (:class:`kinid.tools.grid.GridTask`)."""
    out = Path(out)
    parts = [f"<h2>Table</h2>{_csv_table(out / 'table.csv')}"]
    if (out / "recordings.csv").is_file():
        parts.append(f"<h2>Per recording</h2>{_csv_table(out / 'recordings.csv')}")
    if (out / "errors.csv").is_file():
        parts.append(f"<h2>Failed runs</h2>{_csv_table(out / 'errors.csv')}")
    figures = sorted(out.glob("*.png")) + sorted(out.glob("recordings/*/*.png"))
    if figures:
        parts.append("<h2>Figures</h2>")
        parts += [
            f'<figure><img src="{_link(p, out)}" alt="{html.escape(p.name)}">'
            f"<figcaption>{html.escape(str(p.relative_to(out)))}</figcaption></figure>"
            for p in figures
        ]
    rows = []
    for task in tasks:
        report = Path(task.out) / "report.html"
        cell = (
            f'<a href="{_link(report, out)}">report.html</a>' if report.is_file() else "not written"
        )
        values = (task.recording, task.label, task.reg, str(task.seed))
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in values))
        rows[-1] += f"<td>{cell}</td></tr>"
    parts.append(
        "<h2>Runs</h2><table><thead><tr><th>recording</th><th>model</th><th>regularizer</th>"
        "<th>seed</th><th>report</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>"
    )
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>kinid compare: {html.escape(out.name)}</title><style>{CSS}</style></head><body>"
        f"<header><h1>kinid compare: {html.escape(out.name)}</h1></header>"
        f"<main>{''.join(parts)}</main></body></html>\n"
    )
    path = out / "index.html"
    atomic_write_text(path, page)
    return path
