"""The terminal progress of `kinid identify` (a bar per training stage) and of a grid."""

from __future__ import annotations

import click

__all__ = ["GridProgress", "Progress"]


class Progress:
    """A progress bar on stderr fed with training history rows.

    Call it with ``(stage, row)`` for every training history row; :meth:`refine` with every
    accepted refinement step; :meth:`close` at the end. ``quiet`` makes every call a no-op.
    """

    FIRST_BEAT_S = 2.0
    """A stage that has said nothing (no bar, no refinement line) for this long names itself..."""
    HEARTBEAT_S = 5.0
    """...and then says it is still working this often."""

    def __init__(self, total: int, quiet: bool) -> None:
        """A progress of ``total`` autoencoder epochs (silent when ``quiet``)."""
        import threading

        self.quiet = quiet
        self.total = total
        self.bar = None
        self.done = 0
        self.stage = None
        self.refining = False
        self.working: tuple[str, float] | None = None  # the stage started, when it started
        self.last_output = 0.0
        self.beats = 0
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.heart = None

    def started(self, name: str) -> None:
        """A stage begins: its name now, then ``still working`` lines while it says nothing."""
        import threading
        import time

        if self.quiet:
            return
        with self.lock:
            self.close()
            self.stage = None
            now = time.monotonic()
            self.working, self.last_output, self.beats = (name, now), now, 0
        if self.heart is None:
            self.heart = threading.Thread(target=self._beat, daemon=True)
            self.heart.start()

    def _beat(self) -> None:
        import time

        while not self.stop.wait(1.0):
            with self.lock:
                if self.working is None or self.bar is not None or self.refining:
                    continue
                now = time.monotonic()
                wait = self.HEARTBEAT_S if self.beats else self.FIRST_BEAT_S
                if now - self.last_output >= wait:
                    name, began = self.working
                    more = " still working," if self.beats else ""
                    click.echo(f"{name:<11} ...{more} {now - began:.0f} s", err=True)
                    self.last_output, self.beats = now, self.beats + 1

    def __call__(self, stage: str, row) -> None:
        """One training history ``row`` of ``stage`` (a new stage starts a new bar)."""
        if self.quiet:
            return
        with self.lock:
            self._row(stage, row)

    def _row(self, stage: str, row) -> None:
        import time

        self.last_output = time.monotonic()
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
        import time

        if self.quiet:
            return
        with self.lock:
            if self.stage != "refine":
                self.close()
                self.stage = "refine"
            stream = click.get_text_stream("stderr")
            stream.write(f"\rrefine       iteration {iteration:3d}  cost {cost:.8g}")
            stream.flush()
            self.refining = True
            self.last_output = time.monotonic()

    def finish(self) -> None:
        """End the progress: the current bar or line, and the heartbeat."""
        self.stop.set()
        with self.lock:
            self.working = None
            self.close()

    def close(self) -> None:
        """End the current bar or refinement line."""
        if self.refining:
            click.get_text_stream("stderr").write("\n")
            self.refining = False
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


def _clock(seconds: float) -> str:
    seconds = max(int(round(seconds)), 0)
    hours, rest = divmod(seconds, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


class GridProgress:
    """The progress of a grid on stderr: done/total, failures, elapsed time, ETA.

    Call it with each finished run's record (:func:`kinid.tools.grid.run_task`'s); :meth:`tick`
    redraws the clock; :meth:`close` prints the final line. On a terminal, a bar is redrawn in
    place under one line per finished run; otherwise (a file, a pipe, CI) every finished run is
    one plain line with the counts. ``quiet`` makes every call a no-op.
    """

    WIDTH = 24

    def __init__(
        self,
        total: int,
        *,
        skipped: int = 0,
        quiet: bool = False,
        show_recording: bool = False,
        stream=None,
        clock=None,
    ) -> None:
        """A progress over ``total`` runs to do (``skipped`` finished before, not counted).

        Args:
            total: Runs to do.
            skipped: Runs already finished (a rerun), shown in the final line.
            quiet: Print nothing.
            show_recording: Name each run's recording too (a grid on several recordings).
            stream: Where to write (default stderr).
            clock: A ``time.monotonic``-like function (for tests).
        """
        import time

        self.total = total
        self.skipped = skipped
        self.quiet = quiet
        self.show_recording = show_recording
        self.stream = stream if stream is not None else click.get_text_stream("stderr")
        self.clock = clock or time.monotonic
        self.start = self.clock()
        self.done = 0
        self.failed = 0
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.drawn = False

    def counts(self) -> str:
        """``3/12 done, 1 failed, 0:42 elapsed, ETA 1:50``."""
        elapsed = self.clock() - self.start
        eta = (
            _clock(elapsed / self.done * (self.total - self.done))
            if self.done and self.done < self.total
            else ("0:00" if self.done else "?")
        )
        return (
            f"{self.done}/{self.total} done, {self.failed} failed, "
            f"{_clock(elapsed)} elapsed, ETA {eta}"
        )

    def describe(self, record: dict) -> str:
        """One run's line: what it is, then its val_mse and time, or its error."""
        task = record["task"]
        what = f"{task['label']} {task['reg']} seed {task['seed']}"
        if self.show_recording and task.get("recording"):
            what = f"{task['recording']}: {what}"
        if "error" in record:
            return f"{what}: FAILED: {record['error']}"
        return f"{what}: val_mse {record['metrics']['val_mse']:.3g} in {record['seconds']:.0f} s"

    def __call__(self, record: dict) -> None:
        """One finished run."""
        if self.quiet:
            return
        self.done += 1
        self.failed += "error" in record
        if self.tty:
            self.stream.write("\r\033[K" + self.describe(record) + "\n")
            self._draw()
        else:
            self.stream.write(f"[{self.counts()}] {self.describe(record)}\n")
        self.stream.flush()

    def _draw(self) -> None:
        filled = self.WIDTH * self.done // max(self.total, 1)
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        self.stream.write(f"\r\033[Kgrid [{bar}] {self.counts()}")
        self.stream.flush()
        self.drawn = True

    def tick(self) -> None:
        """Redraw the bar's clock (a terminal only)."""
        if not self.quiet and self.tty:
            self._draw()

    def close(self) -> None:
        """End the bar and print how the grid went."""
        if self.quiet:
            return
        if self.drawn:
            self.stream.write("\r\033[K")
        elapsed = _clock(self.clock() - self.start)
        kept = f", {self.skipped} finished before and kept" if self.skipped else ""
        self.stream.write(f"grid: {self.done} runs in {elapsed}, {self.failed} failed{kept}\n")
        self.stream.flush()
