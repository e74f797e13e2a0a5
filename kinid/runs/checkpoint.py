"""Checkpoints of an identification run in its output directory, and resuming from them.

A :class:`Checkpointer` given to :func:`kinid.identify.run.identify` saves the run's state into the
output directory at every stage boundary and, inside the autoencoder stage, at the end of an
epoch once ``every`` seconds have passed since the last save (``every=0``: every epoch). A saved
state holds everything the rest of the run depends on: the chain's parameters (model geometry,
trackers, registration), the encoder's and the regularizer's parameters and buffers, every random
generator (torch's global one, CUDA's, the run's ``torch.Generator``, numpy's and Python's global
ones), the results of the finished stages (warm-up and training outcomes with their history,
start metrics, initial guess, refinement, angles, report) and, inside the autoencoder stage, the
training loop (Adam's state, epoch and step, the learning-rate back-off, the best and the last
good states). Modules are saved by ``state_dict`` plus their public plain attributes (numbers,
strings, containers of those, tensors), so a plugin must keep its state there; the recording and
the dataset are treated as read-only. Resuming rebuilds the run's structure by running the
``prepare`` stage again (it is deterministic), loads that state and continues, so a resumed run
ends bit-identical to an uninterrupted one on the same machine (same library versions, same
number of CPU threads). A stage other than the autoencoder is atomic: a run killed inside it
repeats it from the previous boundary.

Files in the output directory while the run is not finished:

- ``checkpoint.pt``: the state, replaced atomically (written to a temporary file in the same
  directory, flushed and fsynced, then renamed over the old one), so a kill at any moment leaves
  the previous checkpoint valid. It is read with ``torch.load(weights_only=True)``: plain
  tensors, numbers, strings and containers, no pickled code.
- ``run.json``: what started the run (the command's inputs and options, the configuration, the
  stages, the SHA-256 of the model and data files), written once, before the first checkpoint.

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

import dataclasses
import hashlib
import importlib
import json
import os
import random
import shlex
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, get_type_hints

import numpy as np
import torch

from kinid.errors import KinidError

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyConfig, IdentifyRun
    from kinid.model.kinematic_model import KinematicModel
    from kinid.recording.recording import Recording

__all__ = [
    "CHECKPOINT_FILE",
    "INPUTS_FILE",
    "DEFAULT_EVERY",
    "CheckpointError",
    "Checkpointer",
    "atomic_save",
    "config_from_dict",
    "file_digest",
    "read_inputs",
    "resume_command",
]

CHECKPOINT_FILE = "checkpoint.pt"
"""The saved state, in the output directory."""
INPUTS_FILE = "run.json"
"""What started the run, in the output directory."""
DEFAULT_EVERY = 30.0
"""Seconds of wall time between checkpoints inside the autoencoder stage."""
FORMAT = 1
"""Version of the checkpoint layout."""

_STRUCTURE = frozenset(
    {
        "model",
        "recording",
        "config",
        "chain",
        "dataset",
        "encoder",
        "regularizer",
        "geometry",
        "progress",
        "refine_progress",
        "generator",
        "initial",
        "checkpoint",
    }
)
"""Fields of :class:`kinid.identify.run.IdentifyRun` that ``prepare`` rebuilds or the caller gives;
every other field is saved."""
_MODULES = ("chain", "encoder", "regularizer")
_NDARRAY = "__kinid_ndarray__"
_DATACLASS = "__kinid_dataclass__"


class CheckpointError(KinidError):
    """A run directory cannot be resumed (or a checkpoint cannot be written).

    Attributes:
        path: The run directory (or file) at fault.
        reason: What is wrong, without the path.
    """

    def __init__(self, reason: str, *, path: str | Path) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def resume_command(directory: str | Path) -> str:
    """The shell command that continues the run in ``directory``."""
    return f"kinid identify --resume {shlex.quote(str(directory))}"


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not supported here (Windows): the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_save(write: Callable[[object], None], path: str | Path) -> None:
    """Write ``path`` so that it always holds either its old content or the whole new one.

    ``write(handle)`` fills a temporary file (binary) in the same directory, which is flushed,
    fsynced and renamed over ``path``; on any error, or Ctrl-C, the temporary file is removed
    and ``path`` is left as it was. A kill leaves at most a hidden ``.NAME.*.tmp`` file.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


# --- values to plain tensors and containers, and back ------------------------------------------


def _pack(value, where: str):
    """``value`` as tensors, numbers, strings, lists, tuples and dicts (``weights_only``-safe)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, torch.Tensor):
        return value.detach()
    if isinstance(value, np.ndarray):
        return {_NDARRAY: torch.from_numpy(np.array(value, copy=True))}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _pack(v, f"{where}[{k!r}]") for k, v in value.items()}
    if isinstance(value, list):
        return [_pack(v, where) for v in value]
    if isinstance(value, tuple):
        return tuple(_pack(v, where) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value)
        names = [f.name for f in dataclasses.fields(value)]
        names += [k for k in getattr(value, "__dict__", {}) if k not in names]  # set later
        fields = {name: _pack(getattr(value, name), f"{where}.{name}") for name in names}
        return {_DATACLASS: f"{cls.__module__}:{cls.__qualname__}", "fields": fields}
    raise TypeError(f"{where}: cannot checkpoint a {type(value).__name__}")


_PLAIN = (type(None), bool, int, float, str)


def _is_plain(value) -> bool:
    if isinstance(value, _PLAIN):
        return True
    if isinstance(value, (tuple, list)):
        return all(_is_plain(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _is_plain(v) for k, v in value.items())
    return False


def _attributes(module: torch.nn.Module) -> dict[str, dict]:
    """Public plain attributes (numbers, strings, their containers, tensors) of every submodule.

    What ``state_dict`` misses: a joint's ``range`` changed by a stage, a plugin's counter.
    """
    out = {}
    for name, sub in module.named_modules():
        attrs = {
            key: value.detach() if isinstance(value, torch.Tensor) else value
            for key, value in vars(sub).items()
            if not key.startswith("_") and (_is_plain(value) or isinstance(value, torch.Tensor))
        }
        if attrs:
            out[name] = attrs
    return out


def _set_attributes(module: torch.nn.Module, saved: dict[str, dict]) -> None:
    subs = dict(module.named_modules())
    for name, attrs in saved.items():
        sub = subs.get(name)
        if sub is None:
            continue
        for key, value in attrs.items():
            current = getattr(sub, key, None)
            if isinstance(value, torch.Tensor) and isinstance(current, torch.Tensor):
                value = value.to(current.device)
            setattr(sub, key, value)


def _unpack(value, device: torch.device):
    if isinstance(value, torch.Tensor):
        return value.to(device)
    if isinstance(value, list):
        return [_unpack(v, device) for v in value]
    if isinstance(value, tuple):
        return tuple(_unpack(v, device) for v in value)
    if not isinstance(value, dict):
        return value
    if _NDARRAY in value:
        return value[_NDARRAY].numpy()
    if _DATACLASS in value:
        module, _, name = value[_DATACLASS].partition(":")
        if module.split(".")[0] not in ("kinid", "kinid_plugins"):
            raise TypeError(f"refusing to rebuild {value[_DATACLASS]} from a checkpoint")
        cls = importlib.import_module(module)
        for part in name.split("."):
            cls = getattr(cls, part)
        fields = {k: _unpack(v, device) for k, v in value["fields"].items()}
        init = {f.name for f in dataclasses.fields(cls) if f.init}
        obj = cls(**{k: v for k, v in fields.items() if k in init})
        for key, item in fields.items():
            if key not in init:
                setattr(obj, key, item)
        return obj
    return {k: _unpack(v, device) for k, v in value.items()}


def _rng_state() -> dict:
    numpy_state = np.random.get_state()
    state = {
        "torch": torch.get_rng_state(),
        "numpy": (
            numpy_state[0],
            torch.from_numpy(numpy_state[1].astype(np.int64)),
            *numpy_state[2:],
        ),
        "python": random.getstate(),
        "cuda": None,
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    name, keys, *rest = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), *rest))
    random.setstate(_as_tuples(state["python"]))
    if state["cuda"] is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _as_tuples(value):
    if isinstance(value, (list, tuple)):
        return tuple(_as_tuples(v) for v in value)
    return value


def config_from_dict(data: dict) -> IdentifyConfig:
    """Rebuild an :class:`kinid.identify.run.IdentifyConfig` from its ``as_dict()``."""
    from kinid.identify.run import IdentifyConfig

    return _dataclass_from_dict(IdentifyConfig, data)


def _dataclass_from_dict(cls, data: dict):
    try:
        hints = get_type_hints(cls)
    except Exception:  # an annotation that does not resolve here: use its text
        hints = {f.name: f.type for f in dataclasses.fields(cls)}
    defaults = cls()
    values = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value = data[f.name]
        current = getattr(defaults, f.name)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            value = _dataclass_from_dict(type(current), value)
        elif isinstance(value, list) and "tuple" in str(hints.get(f.name, "")):
            value = tuple(value)
        values[f.name] = value
    return cls(**values)


# --- the inputs of a CLI run ------------------------------------------------------------------


def read_inputs(inputs: dict, *, check: bool = True) -> tuple[KinematicModel, Recording]:
    """Load the model and read the recording that ``inputs`` (``run.json``'s) name.

    Args:
        inputs: ``robot``, ``data`` (paths as given and ``*_abs``), ``format``,
            ``allow_pickle``, ``units``, ``mapping`` and, with ``check``, ``digests``.
        check: Refuse files whose SHA-256 differs from ``inputs["digests"]``.

    Raises:
        CheckpointError: A file changed since the run started.
        KinidError: The file cannot be read (as for a new run).
    """
    from kinid.model.load import load_robot
    from kinid.recording.io import read_recording

    paths = {}
    for key in ("robot", "data"):
        given = Path(inputs[key])
        absolute = Path(inputs.get(f"{key}_abs", given))
        paths[key] = given if given.resolve() == absolute else absolute
    model = load_robot(paths["robot"])
    recording = read_recording(
        paths["data"],
        format=inputs.get("format"),
        allow_pickle=bool(inputs.get("allow_pickle", False)),
        units=inputs.get("units"),
        mapping=inputs.get("mapping") or None,
    )
    if check:
        for key, path in paths.items():
            expected = inputs.get("digests", {}).get(key)
            if expected is not None and file_digest(path) != expected:
                raise CheckpointError(
                    f"the {'model' if key == 'robot' else 'data'} file {path} changed since the "
                    "run started (its SHA-256 differs); a resumed run would not match. Start a "
                    "new run",
                    path=inputs.get("directory", path),
                )
    return model, recording


# --- the checkpointer --------------------------------------------------------------------------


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
        if not directory.is_dir():
            raise CheckpointError("no such run directory to resume", path=directory)
        if (directory / "report.json").exists():
            raise CheckpointError(
                "the run is finished (report.json is written); nothing to resume", path=directory
            )
        checkpoint, inputs = directory / CHECKPOINT_FILE, directory / INPUTS_FILE
        if not checkpoint.is_file() or not inputs.is_file():
            missing = CHECKPOINT_FILE if not checkpoint.is_file() else INPUTS_FILE
            raise CheckpointError(
                f"no {missing}: not an interrupted kinid identify run (it is written after the "
                "prepare stage), nothing to resume",
                path=directory,
            )
        try:
            meta = json.loads(inputs.read_text(encoding="utf-8"))
            state = torch.load(checkpoint, map_location="cpu", weights_only=True)
        except Exception as exc:  # corrupt or foreign files: say which, in one line
            raise CheckpointError(
                f"cannot read the checkpoint ({CHECKPOINT_FILE} or {INPUTS_FILE}: "
                f"{type(exc).__name__}); it is damaged or was not written by kinid",
                path=directory,
            ) from exc
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise CheckpointError(
                f"{CHECKPOINT_FILE} is not a kinid checkpoint of format {FORMAT}", path=directory
            )
        self = cls(
            directory,
            inputs=meta.get("inputs", {}),
            every=meta.get("every", DEFAULT_EVERY) if every is None else every,
        )
        self._meta = meta
        self.state = state
        self.saved = state.get("label")
        self.inputs["directory"] = str(directory)
        from kinid.version import versions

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
        """The configuration the run was started with."""
        if "config" not in self._meta:
            raise CheckpointError(f"{INPUTS_FILE} has no configuration", path=self.directory)
        return config_from_dict(self._meta["config"])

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
        state = self.state
        assert state is not None
        for name in _MODULES:
            module = getattr(run, name)
            if module is not None and state["modules"].get(name) is not None:
                module.load_state_dict(state["modules"][name])
                _set_attributes(module, state["attributes"][name])
        device = torch.device(run.config.device)
        for name, value in state["run"].items():
            if hasattr(run, name):
                setattr(run, name, _unpack(value, device))
        if run.generator is not None and state["generator"] is not None:
            run.generator.set_state(state["generator"])
        _set_rng_state(state["rng"])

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
        """A :meth:`kinid.identify.training.Trainer.run` ``checkpoint`` callback inside ``stage``."""

        def hook(state: Callable[[], dict]) -> None:
            if time.monotonic() - self._last < self.every:
                return
            loop = state()
            current = {"stage": stage, "state": loop}
            self._save(run, list(self.completed), current, f"{stage} epoch {loop['epoch']}")

        return hook

    def _save(self, run: IdentifyRun, completed: list[str], current, label: str) -> None:
        if self._versions is None:
            from kinid.version import versions

            self._versions = versions()
        modules, attributes = {}, {}
        for name in _MODULES:
            module = getattr(run, name)
            modules[name] = None if module is None else module.state_dict()
            attributes[name] = None if module is None else _attributes(module)
        fields = {}
        for f in dataclasses.fields(run):
            value = getattr(run, f.name)
            if f.name in _STRUCTURE or (callable(value) and not dataclasses.is_dataclass(value)):
                continue  # rebuilt by prepare, given by the caller, or a callback
            fields[f.name] = _pack(value, f"run.{f.name}")
        state = {
            "format": FORMAT,
            "label": label,
            "stages": self._meta["stages"],
            "completed": completed,
            "current": current,
            "modules": modules,
            "attributes": attributes,
            "generator": None if run.generator is None else run.generator.get_state(),
            "rng": _rng_state(),
            "run": fields,
            "versions": self._versions,
        }
        if not self._created and self.state is None:
            self._create(state)
        else:
            atomic_save(lambda handle: torch.save(state, handle), self.directory / CHECKPOINT_FILE)
        self._last = time.monotonic()
        self.saved = label

    def _create(self, state: dict) -> None:
        """Make the run directory, with ``run.json`` and the first checkpoint, atomically."""
        from kinid.runs.outputs import check_output_dir, replace_dir_atomically

        check_output_dir(self.directory, self.force)
        text = json.dumps(self._meta, indent=2, allow_nan=False) + "\n"

        def fill(staging: Path) -> None:
            (staging / INPUTS_FILE).write_text(text, encoding="utf-8")
            with open(staging / CHECKPOINT_FILE, "wb") as handle:
                torch.save(state, handle)
                handle.flush()
                os.fsync(handle.fileno())

        replace_dir_atomically(self.directory, fill)
        _fsync_dir(self.directory.resolve().parent)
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
        _fsync_dir(self.directory)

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
