"""The encoder abstraction: measured poses → joint coordinates (neural inverse kinematics).

An encoder is a :class:`torch.nn.Module` subclass of :class:`Encoder`, registered by a plugin
through ``register_encoders``. It is built from an :class:`EncoderContext` (what it may know about
the model and the training data) plus string options from the command line
(``--encoder-option hidden=256,128``), and maps a :class:`kinid.identify.batch.Batch` to a
:class:`Latent`: the mean joint coordinates and, for variational regularizers, their log-variance.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import ClassVar

import torch
from torch import Tensor

from kinid.identify.batch import Batch
from kinid.identify.model_view import ModelView

__all__ = ["Encoder", "EncoderContext", "Latent"]


@dataclass
class Latent:
    """Encoder output for a batch.

    Attributes:
        mean: ``(b, n_dof)`` joint coordinates (the mean for variational encoders).
        logvar: ``(b, n_dof)`` log-variance, or None for deterministic encoders.
    """

    mean: Tensor
    logvar: Tensor | None = None


@dataclass
class EncoderContext:
    """What an encoder is told when it is built.

    Attributes:
        joint_names: Names of q's columns.
        q_center: ``(n_dof,)`` coordinates the encoder should start near (the file's pose).
        q_range: ``(n_dof, 2)`` joint limits (``±inf`` where unlimited).
        n_bodies: Number of tracked bodies in a batch.
        anchored: Whether batches carry an anchor (``Batch.relative`` is then anchor-relative).
        n_train: Number of training frames (``Batch.index`` runs over ``0..n_train-1``).
        train: All training frames as one batch, e.g. to fit an input normalisation.
        variational: Whether the regularizer needs a log-variance (:attr:`Latent.logvar`).
        dtype: Floating dtype of the run.
        tracked_parents: For each tracked body, the index of the nearest tracked body above it
            in the model tree (``-1`` for none).
        dof_bodies: For each column of q, the tracked body whose pose relative to its tracked
            parent the joint moves (``-1`` when not unique).
        refined: Whether a refinement follows the autoencoder; the encoder is then fitted to
            the refined angles at the end (an encoder may pick smaller defaults for that job).
        model: The model's joints, q columns, per-DOF limits and read coordinates
            (:class:`kinid.ModelView`); None only for a context a test builds by hand.
    """

    joint_names: list[str]
    q_center: Tensor
    q_range: Tensor
    n_bodies: int
    anchored: bool
    n_train: int
    train: Batch
    variational: bool = False
    dtype: torch.dtype = torch.float64
    tracked_parents: list[int] = field(default_factory=list)
    dof_bodies: list[int] = field(default_factory=list)
    refined: bool = False
    model: ModelView | None = None

    @property
    def n_dof(self) -> int:
        """Number of joint coordinates."""
        return len(self.joint_names)


class Encoder(torch.nn.Module, abc.ABC):
    """Base class of encoders.

    Subclasses set :attr:`name` and :attr:`description`, accept ``context`` plus keyword
    options (strings from the CLI, to be parsed by the subclass; unknown ones must raise
    :class:`kinid.ConfigError` listing the valid ones) and implement :meth:`forward`.
    """

    name: ClassVar[str]
    """Registry key, the value of ``--encoder``."""
    description: ClassVar[str] = ""
    """One line shown by ``kinid plugins``."""
    supports_variational: ClassVar[bool] = True
    """False when the encoder cannot output a log-variance."""

    lr: ClassVar[float | None] = None
    """Preferred Adam learning rate of this encoder's parameters (None: the run's ``lr``)."""

    def __init__(self, context: EncoderContext, **options: str) -> None:
        super().__init__()
        self.context = context
        self.options: dict[str, object] = {}
        """The encoder's parsed options (subclasses fill it), as ``report.json`` records them."""

    def warm_start(self, chain, batch: Batch) -> bool:
        """Fit the encoder to the starting geometry directly, if it can.

        Returns:
            True when done; False (the default) lets the run fit it by warm-up epochs instead.
        """
        return False

    @abc.abstractmethod
    def forward(self, batch: Batch) -> Latent:
        """Joint coordinates of the frames of ``batch``."""

    def reparametrize(self, scale: Tensor, offset: Tensor) -> bool:
        """Output ``scale · q + offset`` from now on instead of ``q`` (a change of gauge).

        Args:
            scale: ``(n_dof,)`` factors (±1).
            offset: ``(n_dof,)`` offsets added after scaling.

        Returns:
            True when done exactly; False (the default) makes the run refit the encoder.
        """
        return False

    def infer(self, batch: Batch, chain) -> Latent:
        """Joint coordinates for evaluation and export (no sampling, any frames).

        The default is :meth:`forward`; encoders that only know their training frames override
        it (the ``direct`` encoder solves inverse kinematics with ``chain`` for the others).
        """
        return self.forward(batch)
