"""The configuration of an identification run, and its one builder from loose values.

:class:`IdentifyConfig` is what :func:`kinid.identify.run.identify` takes and what ``report.json``
(``config``) and a checkpoint's ``run.json`` record. :meth:`IdentifyConfig.from_options` builds one
from plain values (the command line's options, a grid task's extra fields, ``run.json``'s copy),
converting and checking their types.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Union, get_args, get_origin, get_type_hints

import torch

from kinid.errors import ConfigError
from kinid.identify.learning.encoder_fit import REFIT_EPOCHS
from kinid.identify.learning.training import (
    DEFAULT_EPOCHS,
    PLATEAU_PATIENCE,
    REFINED_MAX_STEPS,
    TrainSettings,
)
from kinid.identify.time_offsets import TIME_OFFSET_MODES
from kinid.options import as_bool, parse_key_values

__all__ = [
    "INIT_METHODS",
    "REFINED_EPOCHS",
    "REFINED_WARMUP_EPOCHS",
    "REFINED_WARMUP_STEPS",
    "WARMUP_EPOCHS",
    "IdentifyConfig",
]

INIT_METHODS = ("auto", "file", "functional")
"""Values of :attr:`IdentifyConfig.init`."""
REFINED_EPOCHS = 20
"""Default autoencoder epochs when the refinement follows."""
WARMUP_EPOCHS = 20
"""Default warm-up epochs of the autoencoder alone (``refine=False``)."""
REFINED_WARMUP_EPOCHS = 10
"""Default warm-up epochs when the refinement follows."""
REFINED_WARMUP_STEPS = 100
"""Adam steps the warm-up takes at most when the refinement follows (rounded up to epochs)."""


@dataclass(frozen=True)
class IdentifyConfig:
    """Everything that configures a run (written to ``report.json`` as ``config``)."""

    reg: str = "ae"
    """Regularizer plugin name (``ae``, ``ica``, ``vae`` or a third party's)."""
    encoder: str = "mlp"
    """Encoder plugin name (``mlp``, ``direct`` or a third party's)."""
    reg_weight: float | None = None
    """Regularizer weight; the plugin's default when None."""
    encoder_options: dict[str, str] = field(default_factory=dict)
    """Encoder options (``KEY=VALUE`` strings from the CLI)."""
    reg_options: dict[str, str] = field(default_factory=dict)
    """Regularizer options."""
    val_fraction: float = 0.1
    """Share of frames (the last ones in time) held out for validation."""
    seed: int = 0
    """Seed of every random choice (weights, batch order, VAE samples)."""
    device: str = "cpu"
    """``cpu`` or ``cuda`` (``cuda:N``)."""
    learn: tuple[str, ...] | None = None
    """Parameter groups to learn; None means every group except ``body_transforms`` (which the
    joint lines and tracker offsets make redundant)."""
    init: str = "auto"
    """Starting geometry: ``file`` (the model file's, trackers at the body frames), ``functional``
    (:func:`kinid.identify.start.functional_start.functional_start`: hinges between tracked bodies
    on
    the data's functional axes and pivots, tracker offsets from a reference frame; needs a tracked
    root segment), or ``auto`` (``functional`` when the root segment is tracked, else ``file``)."""
    refine: bool = True
    """Refine geometry and the training frames' angles by Levenberg-Marquardt after the
    autoencoder (:mod:`kinid.identify.refinement.refine`), then fit the encoder to the result."""
    refine_frames: int = 5000
    """Most training frames (evenly spaced) the refinement uses."""
    robust: bool = True
    """Robust refinement: Huber weights, and (frame, body) pairs whose residual is over
    :data:`kinid.identify.stages.refine.REJECT_OUTLIERS` medians left out as outliers; False is
    plain least squares."""
    refine_iterations: int = 100
    """Most Levenberg-Marquardt iterations (it stops on convergence)."""
    explore: bool = True
    """After the refinement, restart it from the other functional starts of every tracked pair
    with several hinges and keep the lowest cost (:mod:`kinid.identify.start.explore`)."""
    warmup_epochs: int | None = None
    """Epochs fitting only the encoder to the starting geometry (and, without a refinement, to
    a changed gauge it cannot follow exactly); None is :data:`REFINED_WARMUP_EPOCHS` before a
    refinement, :data:`WARMUP_EPOCHS` without one (:meth:`resolved`)."""
    refit_epochs: int = REFIT_EPOCHS
    """Epochs fitting only the encoder to the refined frames' coordinates after the refinement
    (:func:`kinid.identify.learning.encoder_fit.fit_encoder_to_angles`); 0 keeps the encoder as the
    autoencoder left it."""
    reading_scale: bool = False
    """With joint readings, learn a scale of each reading besides its offset
    (``q = s · reading + o``, :mod:`kinid.identify.readings`); False keeps ``s = 1``."""
    time_offset: str = "auto"
    """Estimate each stream of joint readings' time offset to the instrument
    (:mod:`kinid.identify.time_offsets`): ``auto`` when the readings move smoothly while the
    instrument records, ``on``, or ``off`` (one of :data:`TIME_OFFSET_MODES`)."""
    train: TrainSettings = field(default_factory=TrainSettings)
    """Settings of the autoencoder stage."""

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> IdentifyConfig:
        """A checked configuration from loose values.

        Args:
            options: Field names of :class:`IdentifyConfig` and of
                :class:`kinid.identify.learning.training.TrainSettings` (flat, as the command line
                and a
                grid give them) and ``train`` as a mapping (as :meth:`as_dict` writes it); the
                flat ones win. Absent fields keep their defaults. Values are converted to the
                field's type: numbers from numbers or strings, booleans from ``true``/``false``
                strings, ``learn`` from ``"a,b"`` or a list, plugin options from a mapping or
                ``KEY=VALUE`` strings; None where a field allows it.

        Raises:
            ConfigError: An unknown name (the valid ones are listed), a value of the wrong type,
                or a value :meth:`validate` refuses.
        """
        own = {f.name for f in dataclasses.fields(cls)}
        train_names = {f.name for f in dataclasses.fields(TrainSettings)}
        unknown = sorted(set(options) - own - train_names)
        if unknown:
            valid = ", ".join(sorted(own | train_names))
            raise ConfigError(
                f"unknown configuration option {', '.join(map(repr, unknown))}; valid: {valid}"
            )
        train = options.get("train")
        if isinstance(train, TrainSettings):
            train = asdict(train)
        elif train is not None and not isinstance(train, Mapping):
            raise ConfigError(f"configuration option train: expected a mapping, got {train!r}")
        train = {**(train or {}), **{k: v for k, v in options.items() if k in train_names}}
        mine = {k: v for k, v in options.items() if k in own and k != "train"}
        config = cls(
            **_converted(cls, mine), train=TrainSettings(**_converted(TrainSettings, train))
        )
        config.validate()
        return config

    def validate(self) -> None:
        """Check the values.

        Raises:
            ConfigError: A value out of range, or a device that does not exist.
        """
        t = self.train
        checks = [
            (0.0 <= self.val_fraction < 1.0, "--val-fraction must be in [0, 1)"),
            (t.epochs is None or t.epochs >= 0, "--epochs must be >= 0"),
            (
                t.plateau_patience is None or t.plateau_patience >= 0,
                "--plateau-patience must be >= 0",
            ),
            (0.0 <= t.plateau_tolerance < 1.0, "plateau tolerance must be in [0, 1)"),
            (
                self.warmup_epochs is None or self.warmup_epochs >= 0,
                "--warmup-epochs must be >= 0",
            ),
            (self.refit_epochs >= 0, "--refit-epochs must be >= 0"),
            (self.refine_frames >= 1, "--refine-frames must be >= 1"),
            (self.refine_iterations >= 1, "--refine-iterations must be >= 1"),
            (self.init in INIT_METHODS, f"--init must be one of {', '.join(INIT_METHODS)}"),
            (t.batch_size > 0, "--batch-size must be > 0"),
            (t.lr > 0 and math.isfinite(t.lr), "--lr must be a positive number"),
            (t.geometry_lr > 0 and math.isfinite(t.geometry_lr), "--geometry-lr must be > 0"),
            (t.max_steps is None or t.max_steps >= 0, "--max-steps must be >= 0"),
            (t.time_budget is None or t.time_budget > 0, "--time-budget must be > 0 seconds"),
            (t.pos_scale > 0 and t.rot_scale > 0, "loss scales must be > 0"),
            (
                self.reg_weight is None
                or (self.reg_weight >= 0 and math.isfinite(self.reg_weight)),
                "--reg-weight must be a number >= 0",
            ),
            (
                self.time_offset in TIME_OFFSET_MODES,
                f"--time-offset must be one of {', '.join(TIME_OFFSET_MODES)}",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)
        if self.device.startswith("cuda"):
            if not torch.cuda.is_available():
                raise ConfigError(f"--device {self.device}: no CUDA device is available here")
        elif self.device != "cpu":
            raise ConfigError(f"--device {self.device!r}: use cpu or cuda (cuda:N)")

    def resolved(self) -> IdentifyConfig:
        """A copy with the defaults that depend on other settings filled in.

        The autoencoder's epochs default to :data:`REFINED_EPOCHS` when the refinement follows
        (it only has to bring the geometry into the refinement's reach and give the encoder a
        start) and to :data:`kinid.identify.learning.training.DEFAULT_EPOCHS` otherwise; it then
        also
        stops on a plateau of the validation loss
        (:data:`kinid.identify.learning.training.PLATEAU_PATIENCE` evaluations without a 1 % gain).
        The
        warm-up is :data:`REFINED_WARMUP_EPOCHS` or :data:`WARMUP_EPOCHS` epochs the same way.
        Before a refinement the stages' epochs are also capped by a budget of Adam steps
        (:data:`kinid.identify.learning.training.REFINED_MAX_STEPS` for the autoencoder,
        :data:`REFINED_WARMUP_STEPS` for the warm-up, and
        :data:`kinid.identify.learning.encoder_fit.REFIT_STEPS` for the refit), so that a long
        recording
        (more steps per epoch) does not train longer than a short one needs.
        """
        train = self.train
        if train.epochs is None:
            train = replace(train, epochs=REFINED_EPOCHS if self.refine else DEFAULT_EPOCHS)
        if train.plateau_patience is None:
            train = replace(train, plateau_patience=PLATEAU_PATIENCE if self.refine else 0)
        if train.max_steps is None:
            train = replace(train, max_steps=REFINED_MAX_STEPS if self.refine else 0)
        warmup = self.warmup_epochs
        if warmup is None:
            warmup = REFINED_WARMUP_EPOCHS if self.refine else WARMUP_EPOCHS
        if train == self.train and warmup == self.warmup_epochs:
            return self
        return replace(self, train=train, warmup_epochs=warmup)

    def as_dict(self) -> dict:
        """JSON-ready copy."""
        out = asdict(self)
        out["learn"] = None if self.learn is None else list(self.learn)
        return out


# --- converting loose values to a field's type ---------------------------------------------------


def _converted(cls: type, values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` converted to the types of ``cls``'s fields (a dataclass)."""
    hints = get_type_hints(cls)
    return {name: _convert(hints[name], value, name) for name, value in values.items()}


def _convert(hint: Any, value: Any, name: str) -> Any:
    """``value`` as type ``hint`` (the forms :meth:`IdentifyConfig.from_options` accepts)."""
    args = get_args(hint)
    if get_origin(hint) in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        args = get_args(hint)
    origin = get_origin(hint)
    if origin is dict:
        return _plugin_options(value, name)
    if origin is tuple:
        if isinstance(value, str):
            value = value.split(",")
        if not isinstance(value, Iterable):
            raise _wrong(name, value, "a list of names")
        return tuple(v.strip() for v in map(str, value) if v.strip())
    converter = _SCALARS.get(hint)
    if converter is None:  # a type without a loose form: take it as it is
        return value
    try:
        return converter(value)
    except (TypeError, ValueError) as exc:
        raise _wrong(name, value, f"{hint.__name__}") from exc


def _as_int(value: Any) -> int:
    if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
        raise TypeError(value)
    if not isinstance(value, (int, float, str)):
        raise TypeError(value)
    return int(value)


def _as_float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise TypeError(value)
    return float(value)


def _as_bool(value: Any) -> bool:
    if isinstance(value, str):
        return as_bool(value)
    if not isinstance(value, bool):
        raise TypeError(value)
    return value


def _as_str(value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError(value)
    return value


_SCALARS: dict[type, Callable[[Any], Any]] = {
    int: _as_int,
    float: _as_float,
    bool: _as_bool,
    str: _as_str,
}


def _plugin_options(value: Any, name: str) -> dict[str, str]:
    if isinstance(value, Mapping):
        return {str(k): str(v) for k, v in value.items()}
    if isinstance(value, str) or not isinstance(value, Iterable):
        raise _wrong(name, value, "a mapping or KEY=VALUE strings")
    return parse_key_values(value, name)


def _wrong(name: str, value: Any, expected: str) -> ConfigError:
    return ConfigError(f"configuration option {name}: expected {expected}, got {value!r}")
