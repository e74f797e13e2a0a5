"""Figures of an identification run (matplotlib, drawn off-screen)."""

from __future__ import annotations

from pathlib import Path

from kinid.tools.figure_drawing import pyplot
from kinid.tools.figure_worker import FigureWorker, draw

__all__ = ["plot_training", "plot_axes_3d", "training_figure_data", "axes_figure_data"]


def training_figure_data(run) -> dict:
    """What ``training.png`` shows of a finished run, as plain data.

    Args:
        run: A finished :class:`kinid.identify.run.IdentifyRun`.

    Returns:
        The data :func:`kinid.tools.figure_drawing.draw_training` draws.
    """
    history = run.outcome.history
    scales = run.report.get("loss_scales", {})
    metrics = run.report.get("metrics", {})
    return {
        "epochs": [r.epoch for r in history],
        "train_loss": [r.train_loss for r in history],
        "val_loss": [r.val_loss for r in history],
        "best_epoch": run.outcome.best_epoch,
        "seconds": [r.time_s for r in history],
        "val_pos_mm": [r.val_pos_rmse_mm for r in history],
        "val_rot_deg": [r.val_rot_rmse_deg for r in history],
        "loss_label": "loss (scaled residual², 1 = {:g} mm or {:g}°)".format(
            1e3 * scales.get("pos_scale_m", float("nan")),
            57.29577951308232 * scales.get("rot_scale_rad", float("nan")),
        ),
        "title": (
            f"{run.model.name}: --reg {run.config.reg} --encoder {run.config.encoder}   "
            f"val_mse {metrics.get('val_mse', float('nan')):.3g}, "
            f"{metrics.get('val_pos_rmse_mm', float('nan')):.2f} mm, "
            f"{metrics.get('val_rot_rmse_deg', float('nan')):.2f}°"
        ),
    }


def plot_training(run, path: str | Path, worker: FigureWorker | None = None) -> None:
    """``training.png``: train/validation loss per epoch, and validation errors over time.

    Args:
        run: A finished :class:`kinid.identify.run.IdentifyRun`.
        path: PNG file to write.
        worker: The drawing process to draw it in (None: this process).
    """
    draw("training", training_figure_data(run), path, worker)


def _read_csv(path: Path) -> list[dict]:
    import csv

    with Path(path).open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def plot_loss_curves(runs: dict[tuple[str, str], list[Path]], path: str | Path) -> None:
    """Validation loss per epoch of every run, one panel per model, one colour per regularizer.

    Args:
        runs: ``(model label, regularizer)`` → run directories (one per seed).
        path: PNG file to write.
    """
    plt = pyplot()
    models = sorted({model for model, _ in runs})
    regs = sorted({reg for _, reg in runs})
    fig, axes = plt.subplots(
        1, len(models), figsize=(5.2 * len(models), 4.0), squeeze=False, constrained_layout=True
    )
    for ax, model in zip(axes[0], models, strict=True):
        for colour, reg in enumerate(regs):
            for seed, run_dir in enumerate(runs.get((model, reg), [])):
                history = Path(run_dir) / "history.csv"
                if not history.exists():
                    continue
                rows = [r for r in _read_csv(history) if r["stage"] == "autoencoder"]
                ax.semilogy(
                    [int(r["epoch"]) for r in rows],
                    [float(r["val_mse"]) for r in rows],
                    color=f"C{colour}",
                    alpha=0.8,
                    lw=1.2,
                    label=reg if seed == 0 else None,
                )
        ax.set_title(model)
        ax.set_xlabel("epoch")
        ax.set_ylabel("validation MSE (4×4 entries, m)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="regularizer (one line per seed)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_angle_trajectories(
    runs: dict[str, Path], path: str | Path, seconds: float | None = None
) -> None:
    """Encoded joint angles over time of several runs (e.g. AE vs AE+ICA), one panel per joint.

    Args:
        runs: Legend label → run directory (with ``angles.csv``).
        path: PNG file to write.
        seconds: Length of the excerpt shown from the start of the recording (all when None).
    """
    import math

    plt = pyplot()
    tables = {label: _read_csv(Path(d) / "angles.csv") for label, d in runs.items()}
    first = next(iter(tables.values()))
    joints = [c for c in first[0] if c != "time"] if first else []
    fig, axes = plt.subplots(
        len(joints),
        1,
        figsize=(10, 2.2 * max(len(joints), 1)),
        sharex=True,
        squeeze=False,
        constrained_layout=True,
    )
    for row_axes, joint in zip(axes, joints, strict=True):
        ax = row_axes[0]
        for label, rows in tables.items():
            times = [float(r["time"]) if "time" in r else i for i, r in enumerate(rows)]
            start = times[0] if times else 0.0
            keep = [i for i, t in enumerate(times) if seconds is None or t - start <= seconds]
            values = [
                math.degrees(float(rows[i][joint])) if rows[i][joint] else math.nan for i in keep
            ]
            ax.plot([times[i] - start for i in keep], values, lw=1.0, label=label)
        ax.set_ylabel(f"{joint} (deg)")
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(loc="upper right")
    axes[-1][0].set_xlabel("time (s)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


UNCERTAINTY_SCALES = (1, 10, 100, 1000)
"""Magnifications of ``axes.png``'s uncertainty rings: the first that makes them visible."""


def axes_figure_data(
    initial,
    identified,
    title: str = "",
    half_length: float | None = None,
    joints: dict | None = None,
) -> dict:
    """What ``axes.png`` shows (arguments as :func:`plot_axes_3d`), as plain data.

    Returns:
        The data :func:`kinid.tools.figure_drawing.draw_axes` draws: ``lines`` holds, for each
        identified axis, its verdict class, point, direction and standard errors, and
        ``uncertainty_scale`` the magnification of the rings that show them.
    """
    import numpy as np
    import torch

    from kinid.view.scene import line_uncertainty, verdict_class

    with torch.no_grad():
        q = torch.zeros(identified.n_dof, dtype=torch.float64)
        poses = {n: p.numpy() for n, p in identified(q).items()}

    def is_tracker(name: str) -> bool:  # trackers read back from a file are plain links
        return identified.frame_kind(name) == "tracker" or name.endswith("__tracker")

    bodies = [n for n in identified.frame_names if not is_tracker(n)]
    bones = [
        (poses[parent][:3, 3].tolist(), poses[name][:3, 3].tolist())
        for name in bodies
        if (parent := identified.parent(name)) is not None
    ]
    trackers = [  # where the measured poses are: on a start whose frames are elsewhere, apart
        (poses[parent][:3, 3].tolist(), poses[name][:3, 3].tolist())
        for name in identified.frame_names
        if is_tracker(name) and (parent := identified.parent(name)) is not None
    ]
    points = np.stack([poses[n][:3, 3] for n in bodies])
    size = max(float(np.ptp(points, axis=0).max()), 0.05)
    half_length = half_length or 0.08 * size
    near = _measured_near(identified, poses, is_tracker)
    axes: dict[str, list] = {}
    lines: list[dict] = []
    for model, label in ((initial, "initial"), (identified, "identified")):
        with torch.no_grad():
            frames = model.joint_frame_poses(torch.zeros(model.n_dof, dtype=torch.float64))
        axes[label] = []
        for joint_name, pose in frames.items():
            pose = pose.numpy()
            for k, line in enumerate(model.joint(joint_name).lines()):
                if line.axis is None:
                    continue
                a = pose[:3, :3] @ line.axis
                p = pose[:3, :3] @ line.point + pose[:3, 3]
                if joint_name in near:  # the line's piece beside what measures its motion
                    unit = a / (np.linalg.norm(a) or 1.0)
                    p = p + unit * float(np.dot(near[joint_name] - p, unit))
                axes[label].append(((p - half_length * a).tolist(), (p + half_length * a).tolist()))
                if label == "identified":
                    entry = (joints or {}).get(joint_name)
                    axis_std, line_std = line_uncertainty(entry, k)
                    lines.append(
                        {
                            "class": verdict_class((entry or {}).get("identifiability")),
                            "point": p.tolist(),
                            "axis": (a / (np.linalg.norm(a) or 1.0)).tolist(),
                            "axis_std_deg": axis_std,
                            "line_std_mm": line_std,
                        }
                    )
    # the view holds the bodies and every line: an identified line can lie far from the bodies
    # of a start whose frames are not where the data put the joints (the real hand's)
    drawn_pairs = [pair for drawn in axes.values() for pair in drawn] + trackers
    ends = [np.asarray(end) for pair in drawn_pairs for end in pair]
    extent = np.concatenate([points, np.stack(ends)]) if ends else points
    low, high = extent.min(0), extent.max(0)
    size = max(float((high - low).max()), size)
    centre = (low + high) / 2
    return {
        "bones": bones,
        "trackers": trackers,
        "axes": axes,
        "lines": lines,
        "half_length": half_length,
        "uncertainty_scale": _uncertainty_scale(lines, half_length, size),
        "limits": [(float(c - size / 2), float(c + size / 2)) for c in centre],
        "title": title or f"{identified.name}: joint axes, initial (dashed) vs identified",
    }


def _measured_near(model, poses: dict, is_tracker) -> dict:
    """Joint → where the trackers its motion moves are (the nearest of the child's subtree).

    A joint line is drawn around the point of the line nearest to them: where along the line
    its ``point`` lies is a gauge, and a start whose frames are far from the data (the real
    hand's) would otherwise draw the lines far from everything measured.
    """
    import numpy as np

    children: dict[str, list[str]] = {}
    for name in model.frame_names:
        if (parent := model.parent(name)) is not None:
            children.setdefault(parent, []).append(name)
    out = {}
    for body in model.frame_names:
        joints = model.frame_joint_names(body)
        if not joints:
            continue
        level, found = [body], []
        while level and not found:  # breadth first: the nearest trackers below the joint
            found = [c for b in level for c in children.get(b, ()) if is_tracker(c)]
            level = [c for b in level for c in children.get(b, ()) if not is_tracker(c)]
        if found:
            centre = np.mean([poses[f][:3, 3] for f in found], axis=0)
            out.update({joint: centre for joint in joints})
    return out


def _uncertainty_scale(lines: list[dict], half_length: float, size: float) -> int:
    """The first of :data:`UNCERTAINTY_SCALES` whose largest ring is 1.5 % of the model's size.

    An infinite std (a line the data do not determine) has no ring and does not count.
    """
    import math

    finite = lambda v: v is not None and math.isfinite(v)  # noqa: E731 - inf: undetermined
    radii = [
        r
        for line in lines
        for r in (
            half_length * math.tan(math.radians(min(line["axis_std_deg"], 80.0)))
            if finite(line["axis_std_deg"])
            else None,
            1e-3 * line["line_std_mm"] if finite(line["line_std_mm"]) else None,
        )
        if r is not None
    ]
    largest = max(radii, default=0.0)
    for scale in UNCERTAINTY_SCALES:
        if scale * largest >= 0.015 * size:
            return scale
    return UNCERTAINTY_SCALES[-1]


def plot_axes_3d(
    initial,
    identified,
    path: str | Path,
    title: str = "",
    half_length: float | None = None,
    worker: FigureWorker | None = None,
    joints: dict | None = None,
) -> None:
    """The model's bodies at q = 0 with each joint axis drawn as a line, initial vs identified.

    Each identified axis is coloured by its verdict (green determined, orange poorly, red not,
    blue without one) and ringed by its uncertainty: a ring at each end for the cone of the
    axis std, one at the point for the tube of the line std, magnified by the factor the legend
    states (:data:`UNCERTAINTY_SCALES`).

    Args:
        initial: The starting :class:`kinid.KinematicModel`.
        identified: The identified model (same bodies and joints).
        path: PNG file to write.
        title: Figure title.
        half_length: Half the drawn length of each axis line, metres (default: 8 % of the
            model's size).
        worker: The drawing process to draw it in (None: this process).
        joints: ``report.json``'s ``joints`` (verdicts and standard errors; None: neither).
    """
    data = axes_figure_data(initial, identified, title, half_length, joints)
    draw("axes", data, path, worker)
