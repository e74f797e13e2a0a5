"""Figures of an identification run (matplotlib, drawn off-screen)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_training"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_training(run, path: str | Path) -> None:
    """``training.png``: train/validation loss per epoch, and validation errors over time.

    Args:
        run: A finished :class:`kinid.identify.IdentifyRun`.
        path: PNG file to write.
    """
    plt = _pyplot()
    history = run.outcome.history
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    if history:
        epochs = [r.epoch for r in history]
        left.semilogy(epochs, [r.train_loss for r in history], label="train loss")
        left.semilogy(epochs, [r.val_loss for r in history], label="validation loss")
        left.axvline(run.outcome.best_epoch, color="grey", ls=":", label="kept state")
        seconds = [r.time_s for r in history]
        right.plot(seconds, [r.val_pos_rmse_mm for r in history], color="C2", label="position")
        right.set_ylabel("validation position RMSE (mm)")
        twin = right.twinx()
        twin.plot(seconds, [r.val_rot_rmse_deg for r in history], color="C3", label="rotation")
        twin.set_ylabel("validation rotation RMSE (deg)")
        lines = right.get_lines() + twin.get_lines()
        right.legend(lines, [line.get_label() for line in lines], loc="upper right")
        left.legend()
    else:
        left.text(0.5, 0.5, "no training epochs", ha="center", va="center")
    scales = run.report.get("loss_scales", {})
    left.set_xlabel("epoch")
    left.set_ylabel(
        "loss (scaled residual², 1 = {:g} mm or {:g}°)".format(
            1e3 * scales.get("pos_scale_m", float("nan")),
            57.29577951308232 * scales.get("rot_scale_rad", float("nan")),
        )
    )
    right.set_xlabel("training time (s)")
    metrics = run.report.get("metrics", {})
    fig.suptitle(
        f"{run.model.name}: --reg {run.config.reg} --encoder {run.config.encoder}   "
        f"val_mse {metrics.get('val_mse', float('nan')):.3g}, "
        f"{metrics.get('val_pos_rmse_mm', float('nan')):.2f} mm, "
        f"{metrics.get('val_rot_rmse_deg', float('nan')):.2f}°"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
