"""Checkpoints of an identification run in its output directory, and resuming from them.

A :class:`Checkpointer` given to :func:`kinid.identify.run.identify` saves the run's state into the
output directory at every stage boundary and, inside the autoencoder stage, at the end of an
epoch once ``every`` seconds have passed since the last save (``every=0``: every epoch). What is
saved is declared on :class:`kinid.identify.run.IdentifyRun` (:mod:`kinid.runs.state`): the
chain's, the encoder's and the regularizer's ``state_dict`` (so a plugin keeps its state in
parameters, buffers or ``get_extra_state``, not in plain attributes), the joints' limits, the
results of the finished stages, the run's ``torch.Generator`` and the global random generators;
inside the autoencoder stage also the training loop (Adam's state, epoch and step, the
learning-rate back-off, the best and the last good states). The recording and the dataset are
treated as read-only. Resuming rebuilds the run's structure by running the ``prepare`` stage
again (it is deterministic), loads that state and continues, so a resumed run ends bit-identical
to an uninterrupted one on the same machine (same library versions, same number of CPU threads).
A stage other than the autoencoder is atomic: a run killed inside it repeats it from the
previous boundary.

Files in the output directory while the run is not finished (:mod:`kinid.runs.layout`):

- ``checkpoint.pt``: the state, replaced atomically (:func:`kinid.atomic.atomic_write`), so a
  kill at any moment leaves the previous checkpoint valid. It is read with
  ``torch.load(weights_only=True)``: plain tensors, numbers, strings and containers, no pickled
  code.
- ``run.json``: what started the run (the command's inputs and options, the configuration, the
  stages, the SHA-256 of the model and data files; :mod:`kinid.runs.inputs`), written once, before
  the first checkpoint.

:func:`kinid.runs.outputs.write_run` replaces both with the run's output files when it finishes
(``report.json`` last: a directory with a ``report.json`` is a finished run). The directory is
created at the first save, after ``prepare`` (bad data found there leaves nothing behind); with
``force`` an existing directory is replaced at that moment, not at the end. A
:class:`~kinid.errors.KinidError` that ends the run later removes the directory again.

The interval is checked at epoch ends, so the work lost to a kill is at most ``every`` seconds
plus one epoch (or the stage in progress, for the atomic stages: the warm-up, ``refine``).

Non-determinism that a checkpoint cannot remove: ``--time-budget`` (wall time decides the
number of epochs and the learning-rate schedule), a different number of CPU threads or library
version between the interrupted and the resumed process (a warning says so), and on a GPU any
kernel that accumulates with atomics (not verified on a GPU: expect agreement to rounding, not
bit for bit). Wall-clock fields (``timing``, ``history.csv``'s ``time_s``) always differ.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from kinid.atomic import atomic_write, atomic_write_text, fsync_dir, replace_dir_atomically
from kinid.identify.config import IdentifyConfig
from kinid.identify.run import IdentifyRun
from kinid.runs.layout import (
    CHECKPOINT_FILE,
    INPUTS_FILE,
    CheckpointError,
    check_output_dir,
    read_unfinished_run,
    resume_command,
)
from kinid.runs.state import load_run_state, run_state
from kinid.version import versions

__all__ = ["DEFAULT_EVERY", "FORMAT", "CheckpointError", "Checkpointer"]

DEFAULT_EVERY = 30.0
"""Seconds of wall time between checkpoints inside the autoencoder stage."""
FORMAT = 2
"""Version of the checkpoint layout (2: the state :class:`~kinid.identify.run.IdentifyRun`
declares)."""


class Checkpointer:
    """Saves a run's state into its output directory; reads it back to resume.

    A new run: ``Checkpointer(out, inputs=..., every=30)`` given to
    :func:`kinid.identify.run.identify`; the directory is created (replacing an existing one only
    with ``force``) at the first save, after the ``prepare`` stage. Resuming:
    ``Checkpointer.open(out)``, then :func:`~kinid.identify.run.identify` with the same model file,
    recording and :meth:`config` (a fresh model: ``prepare`` adds the trackers again).

    Args:
        directory: The run's output directory.
        inputs: What started the run (written to ``run.json``); free-form, JSON-ready.
        every: Seconds between checkpoints inside the autoencoder stage (0: every epoch).
        force: Replace an existing non-empty ``directory`` at the first save.

    Attributes:
        directory: The output directory.
        inputs: ``run.json``'s ``inputs``.
        every: The interval.
        state: The loaded checkpoint (resuming), else None.
        saved: Description of the last checkpoint written or loaded (``after initial guess``,
            ``autoencoder epoch 12``), or None.
        warnings: Reasons why a resumed run may differ from an uninterrupted one.
        completed: The stages finished so far.
    """

    def __init__(
        self,
        directory: str | Path,
        *,
        inputs: dict | None = None,
        every: float = DEFAULT_EVERY,
        force: bool = False,
    ) -> None:
        if not every >= 0:
            raise CheckpointError(f"checkpoint interval {every!r} must be >= 0 s", path=directory)
        self.directory = Path(directory)
        self.inputs = dict(inputs or {})
        self.every = float(every)
        self.force = force
        self.state: dict | None = None
        self.saved: str | None = None
        self.warnings: list[str] = []
        self.completed: list[str] = []
        self._meta: dict = {}
        self._created = False
        self._versions: dict | None = None
        self._last = time.monotonic()

    # -- resuming

    @classmethod
    def open(cls, directory: str | Path, *, every: float | None = None) -> Checkpointer:
        """The checkpoint of the unfinished run in ``directory``.

        Args:
            directory: A run's output directory.
            every: Interval for the rest of the run (None: the run's own).

        Raises:
            CheckpointError: No such directory, a finished run, no checkpoint, or an unreadable
                one.
        """
        directory = Path(directory)
        meta, state = read_unfinished_run(directory, FORMAT)
        self = cls(
            directory,
            inputs=meta.get("inputs", {}),
            every=meta.get("every", DEFAULT_EVERY) if every is None else every,
        )
        self._meta = meta
        self.state = state
        self.saved = state.get("label")
        self.inputs["directory"] = str(directory)
        now, then = versions(), state.get("versions", {})
        for library in ("kinid", "torch", "numpy"):
            if then.get(library) != now.get(library):
                self.warnings.append(
                    f"{library} {now.get(library)} differs from the interrupted run's "
                    f"{then.get(library)}: the result may differ from an uninterrupted run"
                )
        return self

    @property
    def resuming(self) -> bool:
        """Whether a checkpoint was loaded."""
        return self.state is not None

    def config(self) -> IdentifyConfig:
        """The configuration the run was started with.

        Raises:
            CheckpointError: ``run.json`` has none.
            ConfigError: It is not a valid configuration.
        """
        if "config" not in self._meta:
            raise CheckpointError(f"{INPUTS_FILE} has no configuration", path=self.directory)
        return IdentifyConfig.from_options(self._meta["config"])

    def begin(self, run: IdentifyRun, stages: Sequence[str]) -> set[str]:
        """Start (or resume) checkpointing ``run``; the names of the stages already done.

        Raises:
            CheckpointError: Resuming with another configuration or other stages.
        """
        stages = list(stages)
        config = json.loads(json.dumps(run.config.as_dict()))
        if self.state is None:
            self._meta = {
                "kinid": "identify run (unfinished)",
                "format": FORMAT,
                "resume": resume_command(self.directory),
                "inputs": self.inputs,
                "config": config,
                "stages": stages,
                "every": self.every,
            }
            return set()
        if self._meta.get("config") != config:
            keys = _differences(self._meta.get("config", {}), config)
            raise CheckpointError(
                "the configuration differs from the interrupted run's "
                f"({', '.join(keys)}); resume with the run's own (Checkpointer.config())",
                path=self.directory,
            )
        if list(self.state["stages"]) != stages:
            raise CheckpointError(
                f"the stages ({', '.join(stages)}) differ from the interrupted run's "
                f"({', '.join(self.state['stages'])})",
                path=self.directory,
            )
        self._meta["stages"] = stages
        self.completed = list(self.state["completed"])
        return set(self.completed)

    def restore(self, run: IdentifyRun) -> None:
        """Load the checkpoint into ``run`` (its structure rebuilt by ``prepare``)."""
        assert self.state is not None
        load_run_state(run, self.state["run"])

    def stage_state(self, stage: str) -> dict | None:
        """The state saved inside ``stage`` (the training loop's), to continue it; else None.

        It is handed out once: a stage run again later starts afresh.
        """
        if self.state is None or self.state.get("current") is None:
            return None
        current = self.state["current"]
        if current["stage"] != stage:
            return None
        self.state["current"] = None
        return current["state"]

    # -- saving

    def stage_done(self, run: IdentifyRun, stage: str) -> None:
        """Save at the end of ``stage``."""
        self.completed.append(stage)
        self._save(run, list(self.completed), None, f"after the {stage} stage")

    def training_hook(self, run: IdentifyRun, stage: str) -> Callable[[Callable[[], dict]], None]:
        """A ``checkpoint`` callback of ``Trainer.run`` in ``stage``.

        (:meth:`kinid.identify.learning.training.Trainer.run`.)
        """

        def hook(state: Callable[[], dict]) -> None:
            if time.monotonic() - self._last < self.every:
                return
            loop = state()
            current = {"stage": stage, "state": loop}
            self._save(run, list(self.completed), current, f"{stage} epoch {loop['epoch']}")

        return hook

    def _save(self, run: IdentifyRun, completed: list[str], current, label: str) -> None:
        if self._versions is None:
            self._versions = versions()
        state = {
            "format": FORMAT,
            "label": label,
            "stages": self._meta["stages"],
            "completed": completed,
            "current": current,
            "run": run_state(run),
            "versions": self._versions,
        }
        if not self._created and self.state is None:
            self._create(state)
        else:
            atomic_write(self.directory / CHECKPOINT_FILE, lambda handle: torch.save(state, handle))
        self._last = time.monotonic()
        self.saved = label

    def _create(self, state: dict) -> None:
        """Make the run directory, with ``run.json`` and the first checkpoint, atomically."""
        check_output_dir(self.directory, self.force)
        text = json.dumps(self._meta, indent=2, allow_nan=False) + "\n"

        def fill(staging: Path) -> None:
            atomic_write_text(staging / INPUTS_FILE, text)
            atomic_write(staging / CHECKPOINT_FILE, lambda handle: torch.save(state, handle))

        replace_dir_atomically(self.directory, fill)
        self._created = True

    # -- ending

    def owns(self, directory: str | Path) -> bool:
        """Whether ``directory`` is this run's checkpoint directory (and holds a checkpoint)."""
        directory = Path(directory)
        return (
            directory.resolve() == self.directory.resolve()
            and (directory / CHECKPOINT_FILE).is_file()
        )

    def remove_files(self) -> None:
        """Delete the checkpoint files (the run's outputs are written)."""
        for path in self.directory.iterdir():
            name = path.name
            ours = name in (CHECKPOINT_FILE, INPUTS_FILE) or (
                name.endswith(".tmp")
                and name.startswith((f".{CHECKPOINT_FILE}.", f".{INPUTS_FILE}.", ".final."))
            )
            if ours:
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
        fsync_dir(self.directory)

    def discard(self) -> None:
        """Remove the directory if this checkpointer created it (the run failed on bad input)."""
        if self._created:
            shutil.rmtree(self.directory, ignore_errors=True)
            self._created = False


def _differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    keys = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            keys += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            keys.append(f"{prefix}{key}: {a!r} → {b!r}")
    return keys
