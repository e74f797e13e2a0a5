"""A drawing process started at the beginning of a run, so its figures cost the run nothing.

``kinid identify`` starts a :class:`FigureWorker` before it reads its inputs; the worker imports
matplotlib and draws a first figure on the machine's other core while the run trains, and draws
the run's figures when it is done (:mod:`kinid.tools.figure_drawing`). Whatever goes wrong with
the worker (it could not start, died, or failed on a figure), the figure is drawn in this
process instead, with the same result: the worker only ever saves time.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import threading
import time
from pathlib import Path

from kinid.tools import figure_drawing

__all__ = ["FigureWorker", "draw"]

ANSWER_TIMEOUT_S = 120.0
"""Longest wait for the worker's answer to one figure before drawing it here instead."""


class FigureWorker:
    """A drawing process; a context manager that stops it on exit.

    Args:
        start: Start the process now (False, or not a POSIX system: every figure is drawn in
            this process).
    """

    def __init__(self, start: bool = True) -> None:
        self._process: subprocess.Popen | None = None
        self._ready = False
        self._pending: list[dict] = []
        self._lines = b""  # what the worker wrote and was not yet read as an answer
        if start and os.name == "posix":  # waits on the pipe with select()
            self._start()

    def _start(self) -> None:
        env = {**os.environ, "MPLBACKEND": "Agg"}
        try:
            # -I: by file, without kinid/tools (nor the environment's PYTHON*) on sys.path
            self._process = subprocess.Popen(
                [sys.executable, "-I", "-u", figure_drawing.__file__],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
                encoding="utf-8",
                env=env,
            )
        except OSError:
            self._process = None

    def submit(self, figure: str, data: dict, path: str | Path) -> None:
        """Have ``figure`` drawn into ``path``; it is there once :meth:`finish` returns.

        Args:
            figure: A :data:`~kinid.tools.figure_drawing.DRAWERS` key.
            data: What the drawing function takes.
            path: PNG file to write.
        """
        job = {"figure": figure, "path": str(Path(path).resolve()), "data": data}
        self._pending.append(job)
        process = self._process
        if process is None or process.stdin is None:
            return
        try:
            process.stdin.write(json.dumps(job) + "\n")
            process.stdin.flush()
        except (OSError, ValueError):
            self._stop()

    def finish(self) -> None:
        """Wait for every submitted figure; draw here each one the worker did not.

        Raises:
            Exception: What drawing a figure the worker could not draw raised here.
        """
        pending, self._pending = self._pending, []
        failed = []
        for job in pending:
            if self._process is not None and not self._ready:  # its first line, once warm
                self._ready = self._answer() == "ready"
                if not self._ready:
                    self._stop()
            answer = self._answer() if self._process is not None else ""
            if not answer:  # gone or hung: stop asking it
                self._stop()
            if answer != "ok":
                failed.append(job)
        for job in failed:  # after every answer is read, so none is left for the next job
            figure_drawing.DRAWERS[job["figure"]](job["data"], job["path"])

    def _answer(self) -> str:
        """The worker's next line ("" when it has none within :data:`ANSWER_TIMEOUT_S`).

        Read from the pipe's descriptor into :attr:`_lines`: a buffered ``readline`` after
        ``select`` would take several answers into its buffer at once, and the next ``select``
        would then wait for an answer that already came.
        """
        stdout = self._process.stdout if self._process is not None else None
        if stdout is None:
            return ""
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        try:
            while b"\n" not in self._lines:
                left = deadline - time.monotonic()
                ready, _, _ = select.select([stdout], [], [], max(left, 0.0))
                chunk = os.read(stdout.fileno(), 65536) if ready else b""
                if not chunk:  # timed out, or the worker is gone
                    return ""
                self._lines += chunk
        except (OSError, ValueError):
            return ""
        line, _, self._lines = self._lines.partition(b"\n")
        return line.decode("utf-8", "replace").strip()

    def _stop(self) -> None:
        process, self._process = self._process, None
        if process is not None:
            process.kill()
            process.wait()
            _close_pipes(process)

    def close(self) -> None:
        """Draw what is still pending, then let the process go (it exits on its own)."""
        self.finish()
        process, self._process = self._process, None
        if process is None:
            return
        _close_pipes(process)
        # not waited for here: its interpreter takes a few tenths of a second to shut down
        threading.Thread(target=process.wait, daemon=True).start()

    def __enter__(self) -> FigureWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _close_pipes(process: subprocess.Popen) -> None:
    for pipe in (process.stdin, process.stdout):
        if pipe is not None:
            try:
                pipe.close()
            except OSError:  # a write still buffered for a process that is gone
                pass


def draw(figure: str, data: dict, path: str | Path, worker: FigureWorker | None = None) -> None:
    """Draw ``figure`` into ``path`` now, or submit it to ``worker``.

    With a worker the file is there once :meth:`FigureWorker.finish` returns.
    """
    if worker is None:
        figure_drawing.DRAWERS[figure](data, path)
    else:
        worker.submit(figure, data, path)
