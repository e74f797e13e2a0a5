"""The model-format abstraction every model-file reader/writer plugin implements.

A model format is a subclass of :class:`ModelFormat`, registered by a plugin through the
``register_model_formats`` hook (``register(cls)``). :func:`kinid.load_robot` picks it by the
file's suffix; exports pick it by the output's suffix; ``kinid plugins`` lists it as
``model-format NAME``.
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from kinid.errors import ExportError

if TYPE_CHECKING:
    from kinid.model.kinematic_model import KinematicModel
    from kinid.model.spec import ModelSpec

__all__ = ["ModelFormat"]


class ModelFormat(abc.ABC):
    """Base class of model file formats (URDF, MJCF, ...).

    Subclasses set :attr:`name`, :attr:`suffixes` and :attr:`description`, implement
    :meth:`read`, and implement :meth:`write` when models can be written in the format.
    """

    name: ClassVar[str]
    """Registry key (``urdf``, ``mjcf``)."""
    suffixes: ClassVar[tuple[str, ...]] = ()
    """File-name endings that select this format, lower case with the dot (``(".urdf",)``)."""
    description: ClassVar[str] = ""
    """One line shown by ``kinid plugins``."""

    @abc.abstractmethod
    def read(self, path: Path) -> ModelSpec:
        """Parse ``path`` into a :class:`~kinid.ModelSpec`.

        Raises:
            ModelFileError: The file is malformed or uses a construct kinid does not model (name
                the element and, where known, its line).
        """

    def write(self, model: KinematicModel, path: Path) -> None:
        """Write ``model`` (its current geometry) to ``path`` atomically.

        Raises:
            ExportError: The model cannot be expressed in this format, or the format is
                read-only.
        """
        raise ExportError(f"model format {self.name!r} cannot be written")

    @classmethod
    def can_write(cls) -> bool:
        """Whether the format overrides :meth:`write`."""
        return cls.write is not ModelFormat.write
