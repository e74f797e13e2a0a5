"""Hook specifications of kinid's plugin system (pluggy project name ``kinid``).

A plugin is a module (or object) with functions decorated ``@kinid.hookimpl`` whose names match
the specs below. Built-in plugins live in ``plugins/``; third-party ones are found through the
entry-point group ``kinid``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    import click

    from kinid.identify.learning.encoder import Encoder
    from kinid.identify.learning.regularizer import Regularizer
    from kinid.model.formats.base import ModelFormat
    from kinid.model.joint_type import JointType
    from kinid.recording.format import RecordingFormat

__all__ = ["hookspec", "hookimpl", "PROJECT_NAME"]

PROJECT_NAME = "kinid"
hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


@hookspec
def register_joint_types(register: Callable[[type[JointType]], None]) -> None:
    """Register joint types: call ``register(cls)`` with subclasses of :class:`kinid.JointType`."""


@hookspec
def register_encoders(register: Callable[[type[Encoder]], None]) -> None:
    """Register encoders (poses → joint angles): call ``register(cls)``; ``cls.name`` is the key."""


@hookspec
def register_regularizers(register: Callable[[type[Regularizer]], None]) -> None:
    """Register loss regularizers: call ``register(cls)``; ``cls.name`` is the key."""


@hookspec
def register_recording_formats(register: Callable[[type[RecordingFormat]], None]) -> None:
    """Register recording formats: call ``register(cls)`` with ``RecordingFormat`` subclasses."""


@hookspec
def register_model_formats(register: Callable[[type[ModelFormat]], None]) -> None:
    """Register model file formats: call ``register(cls)`` with ``ModelFormat`` subclasses."""


@hookspec
def register_commands(cli: click.Group) -> None:
    """Add subcommands to the ``kinid`` click group ``cli``."""
