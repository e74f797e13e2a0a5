"""The regularizer abstraction: how a latent is decoded and what the training loss adds.

A regularizer is a :class:`torch.nn.Module` subclass of :class:`Regularizer`, registered by a
plugin through ``register_regularizers`` and chosen with ``--reg``. The training step is

1. ``latent = encoder(batch)``
2. ``q = regularizer.sample(latent)`` (training only; evaluation decodes ``latent.mean``)
3. ``residual = pose_residual(chain(q), measured)``: ``(b, n, 12)``, scaled, zero where missing
4. ``loss = regularizer.reconstruction(residual, context)
   + weight · regularizer.penalty(latent, context)``

where ``context`` is a :class:`RegularizerContext`: the batch's mask, frame numbers, training
set positions and time stamps, the model (:class:`kinid.ModelView`: joints, q columns, per-DOF
limits, read coordinates), and for a regularizer with ``batching = "windows"`` the layout of its
windows of consecutive frames. Before training, :meth:`Regularizer.bind` is called once with the
model, so a regularizer can resolve the names its options give (and refuse a wrong one) before
anything is trained or written. A regularizer's options (``-R key=value``) are declared in
:attr:`Regularizer.option_spec` and parsed by the base class, which refuses unknown ones.

The regularizer may own learnable parameters (the VAE's log standard deviation); they are
trained with the encoder.

Up to kinid 0.1.0 these methods took the ``(b, n)`` mask where they now take the context
(``context.mask``), and unknown options were accepted silently; a regularizer written against
that signature must be updated (declare its options in :attr:`Regularizer.option_spec` instead of
parsing them in ``__init__``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import Tensor

from kinid.errors import PluginError
from kinid.identify.batch import Batch
from kinid.identify.learning.encoder import Latent
from kinid.identify.model_view import ModelView
from kinid.options import parse_options

__all__ = [
    "BATCHINGS",
    "DEFAULT_WINDOW",
    "Regularizer",
    "RegularizerContext",
    "mean_squared_residual",
]

BATCHINGS = ("frames", "windows")
"""Values of :attr:`Regularizer.batching`: shuffled frames, or shuffled windows of consecutive
frames."""
DEFAULT_WINDOW = 16
"""Frames per window (``-R window=``) of a regularizer with ``batching = "windows"``."""


def mean_squared_residual(residual: Tensor, mask: Tensor) -> Tensor:
    """Mean over measured (frame, body) pairs of the squared residual norm."""
    pairs = mask.sum().clamp(min=1)
    return residual.square().sum() / pairs


@dataclass(frozen=True)
class RegularizerContext:
    """What a regularizer knows about the batch besides the latent and the residual.

    Only :attr:`mask` is required, so a test can build a context from a mask alone; the trainer
    fills every field it knows.

    Attributes:
        mask: ``(b, n)`` True where a body was measured.
        frames: ``(b,)`` frame numbers in the recording, or None.
        index: ``(b,)`` positions in the training set (``-1`` for other frames), or None.
        time: ``(b,)`` float64 time stamps in seconds (the recording's), or None when the
            recording has none.
        windows: ``(w, L)`` row numbers of the batch, row ``k`` one window of ``L`` consecutive
            training frames in time order, for a regularizer with ``batching = "windows"``;
            None for shuffled frames. Consecutive means next in the training set: frames that
            are not usable (or are validation frames) are skipped, so two neighbours in a window
            may be further apart than one frame interval; :attr:`time` shows by how much.
        q_scale: ``(n_dof,)`` the residual scale of each coordinate (the rotation scale in
            radians for angles, the position scale in metres for lengths): a change of one
            ``q_scale`` counts like one unit of the scaled residual. None: no scale (1).
        model: The model being trained (:class:`kinid.ModelView`): its joints' names, types,
            q columns, per-DOF limits and which coordinates the joint readings give. None only
            in a context a test builds by hand.
    """

    mask: Tensor
    frames: Tensor | None = None
    index: Tensor | None = None
    time: Tensor | None = None
    windows: Tensor | None = None
    q_scale: Tensor | None = None
    model: ModelView | None = None

    @classmethod
    def of_batch(
        cls,
        batch: Batch,
        windows: Tensor | None = None,
        q_scale: Tensor | None = None,
        model: ModelView | None = None,
    ) -> RegularizerContext:
        """The context of ``batch`` (mask, frames, index, time) with a window layout."""
        return cls(
            mask=batch.mask,
            frames=batch.frames,
            index=batch.index,
            time=batch.time,
            windows=windows,
            q_scale=q_scale,
            model=model,
        )

    def windowed(self, values: Tensor) -> Tensor:
        """``values`` ``(b, ...)`` rearranged as ``(w, L, ...)`` by :attr:`windows`.

        Raises:
            ValueError: The batch is not made of windows (the regularizer's ``batching`` is
                not ``"windows"``).
        """
        if self.windows is None:
            raise ValueError("this batch is not made of windows of consecutive frames")
        return values[self.windows]


def _window_length(text: str) -> int:
    value = int(text)
    if value < 2:
        raise ValueError("expected an integer >= 2")
    return value


class Regularizer(torch.nn.Module):
    """Base class of regularizers; this base is the plain autoencoder (no penalty).

    Args:
        weight: Weight of :meth:`penalty`; :attr:`default_weight` when None.
        **options: Options as given on the command line (strings) or already typed, parsed by
            :attr:`option_spec` into :attr:`options`.

    Attributes:
        weight: Weight of :meth:`penalty` in :meth:`loss`.
        options: The parsed options, one entry per option of :meth:`options_with_window`.
        window: Frames per window for ``batching = "windows"``, None for shuffled frames.

    Raises:
        ConfigError: An unknown option (the message lists the valid ones) or a bad value.
        PluginError: The class sets an unknown :attr:`batching`, or overrides a method with
            the 0.1 signature (a ``mask`` parameter where the context now goes).
    """

    name: ClassVar[str]
    """Registry key, the value of ``--reg``."""
    description: ClassVar[str] = ""
    """One line shown by ``kinid plugins``."""
    default_weight: ClassVar[float] = 0.0
    """Weight used when ``--reg-weight`` is not given."""
    variational: ClassVar[bool] = False
    """True when the encoder must output a log-variance."""
    batching: ClassVar[str] = "frames"
    """How the trainer batches the training frames for this regularizer: ``"frames"``
    (shuffled frames) or ``"windows"`` (shuffled windows of consecutive frames, laid out in
    :attr:`RegularizerContext.windows`; the option ``window``, default :data:`DEFAULT_WINDOW`,
    sets their length)."""
    needs_time: ClassVar[bool] = False
    """True when :meth:`penalty` needs :attr:`RegularizerContext.time` (the trainer then
    refuses a recording without time stamps)."""
    option_spec: ClassVar[Mapping[str, tuple[Callable[[str], Any], Any]]] = {}
    """Option name → ``(parser of the -R string, default)``; ``window`` is added for
    ``batching = "windows"``."""

    def __init__(self, weight: float | None = None, **options: Any) -> None:
        super().__init__()
        cls = type(self)
        if self.batching not in BATCHINGS:
            raise PluginError(
                f"regularizer {self.name!r} ({cls.__qualname__}): unknown batching "
                f"{self.batching!r}; valid: {', '.join(BATCHINGS)}"
            )
        for method in (cls.reconstruction, cls.penalty, cls.loss):
            if "mask" in inspect.signature(method).parameters:
                raise PluginError(
                    f"regularizer {self.name!r} ({cls.__qualname__}): {method.__name__}() takes "
                    "'mask', the kinid 0.1 signature; it now takes a RegularizerContext "
                    "(the mask is context.mask)"
                )
        self.weight = self.default_weight if weight is None else float(weight)
        self.options: dict[str, Any] = parse_options(
            f"regularizer {self.name!r}", options, self.options_with_window()
        )
        self.window: int | None = self.options["window"] if self.batching == "windows" else None

    @classmethod
    def options_with_window(cls) -> dict[str, tuple[Callable[[str], Any], Any]]:
        """:attr:`option_spec`, plus ``window`` for a regularizer batched in windows."""
        spec = dict(cls.option_spec)
        if cls.batching == "windows":
            spec.setdefault("window", (_window_length, DEFAULT_WINDOW))
        return spec

    def bind(self, model: ModelView) -> None:
        """Called once with the model before training (default: nothing).

        The place to resolve what the options name (coordinates, bodies) into columns, and to
        refuse a name the model does not have: raise a :class:`kinid.KinidError` (e.g. the
        :class:`kinid.UnknownNameError` of :meth:`ModelView.column`); the run stops with its
        message, prefixed by the regularizer's name and plugin, before anything is written.
        """

    def sample(self, latent: Latent) -> Tensor:
        """Joint coordinates decoded during training (default: the mean)."""
        return latent.mean

    def reconstruction(self, residual: Tensor, context: RegularizerContext) -> Tensor:
        """Reconstruction loss of a ``(b, n, 12)`` residual (default: mean squared norm)."""
        return mean_squared_residual(residual, context.mask)

    def penalty(self, latent: Latent, context: RegularizerContext) -> Tensor:
        """The regularization term, before weighting (default: zero)."""
        return latent.mean.new_zeros(())

    def loss(
        self, residual: Tensor, latent: Latent, context: RegularizerContext
    ) -> tuple[Tensor, dict]:
        """Total training loss and its parts (``reconstruction``, ``penalty``) as floats."""
        recon = self.reconstruction(residual, context)
        penalty = self.penalty(latent, context)
        total = recon + self.weight * penalty if self.weight else recon
        return total, {"reconstruction": float(recon.detach()), "penalty": float(penalty.detach())}
