"""Drawing a run's figures from plain data (matplotlib, off-screen); also a drawing process.

:mod:`kinid.tools.plotting` turns a run into plain data (numbers, lists, strings) and this module
draws it, either in the same process or in a separate one that started while the run was still
working (:mod:`kinid.tools.figure_worker`): importing matplotlib and drawing the first figure
takes about a second, which on a second core costs a run nothing. Run as a script (by file, so
that importing it does not import kinid or torch), it reads one JSON job per line on stdin
(``{"figure": "training" | "axes", "path": ..., "data": {...}}``) and answers each with one
line, ``ok`` or ``error: ...``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

__all__ = ["draw_training", "draw_axes", "DRAWERS", "pyplot"]

DPI = 110


def pyplot():
    """Matplotlib's pyplot on the off-screen Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def draw_training(data: dict, path: str | Path) -> None:
    """``training.png``: losses per epoch (left), validation errors over time (right).

    Args:
        data: What :func:`kinid.tools.plotting.training_figure_data` gives.
        path: PNG file to write.
    """
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    fig.subplots_adjust(left=0.085, right=0.93, bottom=0.13, top=0.88, wspace=0.35)
    if data["epochs"]:
        left.semilogy(data["epochs"], data["train_loss"], label="train loss")
        left.semilogy(data["epochs"], data["val_loss"], label="validation loss")
        left.axvline(data["best_epoch"], color="grey", ls=":", label="kept state")
        right.plot(data["seconds"], data["val_pos_mm"], color="C2", label="position")
        right.set_ylabel("validation position RMSE (mm)")
        twin = right.twinx()
        twin.plot(data["seconds"], data["val_rot_deg"], color="C3", label="rotation")
        twin.set_ylabel("validation rotation RMSE (deg)")
        lines = right.get_lines() + twin.get_lines()
        right.legend(lines, [line.get_label() for line in lines], loc="upper right")
        left.legend()
    else:
        left.text(0.5, 0.5, "no training epochs", ha="center", va="center")
    left.set_xlabel("epoch")
    left.set_ylabel(data["loss_label"])
    right.set_xlabel("training time (s)")
    fig.suptitle(data["title"])
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def draw_axes(data: dict, path: str | Path) -> None:
    """``axes.png``: the bodies at q = 0 and each joint axis, initial (dashed) vs identified.

    Args:
        data: What :func:`kinid.tools.plotting.axes_figure_data` gives.
        path: PNG file to write.
    """
    plt = pyplot()
    fig = plt.figure(figsize=(7.5, 6.5))
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.93)
    ax = fig.add_subplot(projection="3d")
    for a, b in data["bones"]:
        ax.plot(*zip(a, b, strict=True), color="0.3", lw=2.5, solid_capstyle="round")
        ax.scatter(*b, color="0.3", s=12)
    for k, (a, b) in enumerate(data.get("trackers", ())):  # body → its measured tracker
        ax.plot(*zip(a, b, strict=True), ":", color="0.6", lw=0.9)
        ax.scatter(*b, facecolors="none", edgecolors="0.35", s=22,
                   label="measured tracker (dotted: its body)" if k == 0 else None)  # fmt: skip
    for k, (a, b) in enumerate(data["axes"]["initial"]):
        ax.plot(*zip(a, b, strict=True), "--", color="0.55", lw=1.6,
                label="initial" if k == 0 else None)  # fmt: skip
    lines = data.get("lines") or [{"class": "unknown"}] * len(data["axes"]["identified"])
    size = max(high - low for low, high in data["limits"])
    shown: set[str] = set()
    for (a, b), line in zip(data["axes"]["identified"], lines, strict=True):
        kind = line["class"] if line["class"] in VERDICT_COLOURS else "unknown"
        colour, text = VERDICT_COLOURS[kind]
        ax.plot(*zip(a, b, strict=True), "-", color=colour, lw=1.8,
                label=None if kind in shown else text)  # fmt: skip
        shown.add(kind)
        _rings(ax, line, data.get("half_length") or 0.0, data.get("uncertainty_scale", 1), colour,
               size)  # fmt: skip
    if any(line.get("axis_std_deg") is not None for line in lines):
        ax.plot([], [], "-", color="0.4", lw=0.8, label=_RINGS.format(data["uncertainty_scale"]))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    setters = (ax.set_xlim, ax.set_ylim, ax.set_zlim)
    for setter, (low, high) in zip(setters, data["limits"], strict=True):
        setter(low, high)
    ax.legend(loc="upper left")
    ax.set_title(data["title"])
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


VERDICT_COLOURS = {
    "determined": ("#17702e", "identified: determined"),
    "poorly": ("#d98200", "identified: poorly determined"),
    "not": ("#c01010", "identified: not determined"),
    "unknown": ("C0", "identified"),
}
"""Verdict class → colour and legend text of an identified axis (the viewer's colours)."""
_RINGS = "rings: axis std (cone, at the ends), line std (tube) ×{}"


def _rings(ax, line: dict, half: float, scale: float, colour: str, size: float) -> None:
    """The uncertainty rings of one identified axis (see :func:`draw_axes`)."""
    import math

    import numpy as np

    if "point" not in line:
        return
    p, a = np.asarray(line["point"]), np.asarray(line["axis"])
    u = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    t = np.linspace(0, 2 * math.pi, 33)[:, None]
    rings = []
    if line.get("axis_std_deg") is not None and math.isfinite(line["axis_std_deg"]):
        r = half * math.tan(math.radians(min(scale * line["axis_std_deg"], 80.0)))
        rings += [(p + s * half * a, r) for s in (-1, 1)]
    if line.get("line_std_mm") is not None and math.isfinite(line["line_std_mm"]):
        rings.append((p, scale * 1e-3 * line["line_std_mm"]))
    for centre, r in rings:
        r = min(r, 0.5 * size)  # a poorly determined line's ring stays inside the figure
        ring = centre + r * (np.cos(t) * u + np.sin(t) * v)
        ax.plot(*ring.T, "-", color=colour, lw=0.8, alpha=0.7)


DRAWERS = {"training": draw_training, "axes": draw_axes}
"""Figure kind → drawing function."""


def _warm_up() -> None:
    """Import matplotlib and draw once (fonts, the Agg canvas), so later figures are quick."""
    import io

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, 1], label="x")
    ax.legend()
    fig.savefig(io.BytesIO(), format="png", dpi=20)
    plt.close(fig)


def serve(stdin=sys.stdin, stdout=sys.stdout) -> None:
    """Answer drawing jobs, one JSON line in and one line out each, until stdin closes."""
    _warm_up()
    stdout.write("ready\n")
    stdout.flush()
    for line in stdin:
        try:
            job = json.loads(line)
            DRAWERS[job["figure"]](job["data"], job["path"])
            answer = "ok"
        except Exception as exc:  # noqa: BLE001 - reported to the caller, who draws it itself
            answer = "error: " + f"{type(exc).__name__}: {exc}".replace("\n", " ")
        stdout.write(answer + "\n")
        stdout.flush()


if __name__ == "__main__":
    try:
        serve()
    except (KeyboardInterrupt, BrokenPipeError):  # the run was interrupted: nothing to say
        pass
