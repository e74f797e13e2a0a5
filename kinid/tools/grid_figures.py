"""The figure of a grid over several recordings: validation MSE per recording, per model × reg.

:func:`plot_recordings_val_mse` draws one panel per model, the recordings along the x axis, one
colour per regularizer: every seed's value as a dot and the seeds' mean as a dash (joined by a
faint line), so a recording on which a model does worse, or a failing cell, stands out.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["plot_recordings_val_mse"]


def plot_recordings_val_mse(
    values: Mapping[tuple[str, str], Mapping[str, Sequence[float]]],
    recordings: Sequence[str],
    path: str | Path,
) -> None:
    """``val_mse_per_recording.png``: validation MSE of every run, per recording.

    Args:
        values: ``(model label, regularizer)`` → recording label → the finished runs' val_mse.
        recordings: The recording labels, in the order of the x axis.
        path: PNG file to write.
    """
    import math

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    models = sorted({model for model, _ in values})
    regs = sorted({reg for _, reg in values})
    width = max(5.2, 0.55 * len(recordings) + 2.5)
    fig, axes = plt.subplots(
        len(models),
        1,
        figsize=(width, 3.4 * max(len(models), 1)),
        squeeze=False,
        constrained_layout=True,
    )
    x = list(range(len(recordings)))
    spread = 0.25 / max(len(regs), 1)
    for row, model in zip(axes, models, strict=True):
        ax = row[0]
        for colour, reg in enumerate(regs):
            per = values.get((model, reg), {})
            offset = (colour - (len(regs) - 1) / 2) * spread
            means = []
            for i, name in enumerate(recordings):
                runs = [v for v in per.get(name, []) if v is not None and math.isfinite(v)]
                ax.scatter([i + offset] * len(runs), runs, color=f"C{colour}", s=14, alpha=0.7)
                means.append(sum(runs) / len(runs) if runs else math.nan)
            xs = [i + offset for i in x]
            ax.plot(xs, means, color=f"C{colour}", lw=1.0, alpha=0.35)
            ax.plot(xs, means, "_", color=f"C{colour}", ms=16, mew=2.2, label=f"{reg} (mean)")
        ax.set_yscale("log")
        ax.set_title(model)
        ax.set_ylabel("validation MSE")
        ax.set_xticks(x)
        tilt = len(recordings) > 4
        ax.set_xticklabels(recordings, rotation=40 if tilt else 0, ha="right" if tilt else "center")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="regularizer (dots: seeds)", fontsize="small")
    fig.savefig(path, dpi=110)
    plt.close(fig)
