"""The terminal progress of ``kinid identify``: a bar per training stage, a refinement line."""

from __future__ import annotations

import click

__all__ = ["Progress"]


class Progress:
    """A progress bar on stderr fed with training history rows.

    Call it with ``(stage, row)`` for every training history row; :meth:`refine` with every
    accepted refinement step; :meth:`close` at the end. ``quiet`` makes every call a no-op.
    """

    def __init__(self, total: int, quiet: bool) -> None:
        """A progress of ``total`` autoencoder epochs (silent when ``quiet``)."""
        self.quiet = quiet
        self.total = total
        self.bar = None
        self.done = 0
        self.stage = None
        self.refining = False

    def __call__(self, stage: str, row) -> None:
        """One training history ``row`` of ``stage`` (a new stage starts a new bar)."""
        if self.quiet:
            return
        if stage != self.stage:
            self.close()
            self.stage = stage
            length = self.total if stage == "autoencoder" else row.epoch
            self.bar = click.progressbar(
                length=max(length, 1),
                label=f"{stage:<11}",
                file=click.get_text_stream("stderr"),
                show_eta=True,
                show_pos=True,
                item_show_func=lambda text: text,
            )
            self.bar.__enter__()
            self.done = 0
        text = (
            f"loss {row.train_loss:.4g}/{row.val_loss:.4g}  val_mse {row.val_mse:.3g}  "
            f"{row.val_pos_rmse_mm:.2f} mm  {row.val_rot_rmse_deg:.2f}°"
        )
        step = max(row.epoch - self.done, 0)
        self.done = row.epoch
        self.bar.update(step, current_item=text)

    def refine(self, iteration: int, cost: float) -> None:
        """One accepted Levenberg-Marquardt step (a line rewritten in place on stderr)."""
        if self.quiet:
            return
        if self.stage != "refine":
            self.close()
            self.stage = "refine"
        stream = click.get_text_stream("stderr")
        stream.write(f"\rrefine       iteration {iteration:3d}  cost {cost:.8g}")
        stream.flush()
        self.refining = True

    def close(self) -> None:
        """End the current bar or refinement line."""
        if self.refining:
            click.get_text_stream("stderr").write("\n")
            self.refining = False
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None
