"""Hook specifications of kinid's plugin system (pluggy project name ``kinid``).

A plugin is a module (or object) with functions decorated ``@kinid.hookimpl`` whose names match
the specs below. Built-in plugins live in ``plugins/``; third-party ones are found through the
entry-point group ``kinid``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pluggy

__all__ = ["hookspec", "hookimpl", "PROJECT_NAME"]

PROJECT_NAME = "kinid"
hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


@hookspec
def register_joint_types(register: Callable[[type], None]) -> None:
    """Register joint types: call ``register(cls)`` with subclasses of :class:`kinid.JointType`."""


@hookspec
def register_encoders(register: Callable[[type], None]) -> None:
    """Register encoders (poses → joint angles): call ``register(cls)``; ``cls.name`` is the key."""


@hookspec
def register_regularizers(register: Callable[[type], None]) -> None:
    """Register loss regularizers: call ``register(cls)``; ``cls.name`` is the key."""


@hookspec
def register_commands(cli: Any) -> None:
    """Add subcommands to the ``kinid`` click group ``cli``."""
