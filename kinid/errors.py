"""The kinid error hierarchy.

Every error kinid raises on bad input derives from :class:`KinidError`. Subclasses carry their
context as attributes (the file, the element, the valid choices) and put it in the message, so the
CLI can show a single line and a program can still inspect what went wrong.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "KinidError",
    "ModelFileError",
    "ModelStructureError",
    "UnknownNameError",
    "DuplicateNameError",
    "ExportError",
    "PluginError",
    "DataError",
    "ConfigError",
]


class KinidError(Exception):
    """Root of every error kinid raises on purpose."""


def _where(path: str | Path | None, element: str | None, line: int | None) -> str:
    parts = []
    if path is not None:
        parts.append(str(path) + (f":{line}" if line is not None else ""))
    if element is not None:
        parts.append(element)
    return ": ".join(parts)


class ModelFileError(KinidError):
    """A model file is missing, unreadable, malformed or uses an unsupported construct.

    Attributes:
        path: The file at fault.
        element: A short description of the XML element at fault (``<joint name="j1">``), if any.
        line: The line number in ``path``, if known.
        reason: What is wrong, without the location prefix.
    """

    def __init__(
        self,
        reason: str,
        *,
        path: str | Path | None = None,
        element: str | None = None,
        line: int | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.element = element
        self.line = line
        self.reason = reason
        where = _where(path, element, line)
        super().__init__(f"{where}: {reason}" if where else reason)


class ModelStructureError(ModelFileError):
    """The kinematic tree is invalid: a missing parent/child, a loop, several roots."""


class UnknownNameError(KinidError, KeyError):
    """A name (plugin, joint type, body, joint) is not known.

    Attributes:
        kind: What kind of name it is (``"regularizer"``, ``"body"``...).
        name: The name that was asked for.
        available: The valid names.
    """

    def __init__(self, kind: str, name: str, available: Iterable[str], context: str = "") -> None:
        self.kind = kind
        self.name = name
        self.available = sorted(available)
        listing = ", ".join(self.available) if self.available else "(none)"
        prefix = f"{context}: " if context else ""
        super().__init__(f"{prefix}unknown {kind} {name!r}; available: {listing}")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class DuplicateNameError(KinidError):
    """A registry or model already holds an entry of this name.

    Attributes:
        kind: What kind of name it is.
        name: The duplicated name.
    """

    def __init__(self, kind: str, name: str, context: str = "") -> None:
        self.kind = kind
        self.name = name
        prefix = f"{context}: " if context else ""
        super().__init__(f"{prefix}duplicate {kind} name {name!r}")


class ExportError(KinidError):
    """A model cannot be written in the requested format (e.g. a joint type URDF cannot express)."""


class PluginError(KinidError):
    """A plugin is broken: a bad registration, a misspelled hook, a failing import."""


class DataError(KinidError):
    """A recording is unreadable or its content is unusable.

    Attributes:
        path: The data file at fault, if any.
        body: The body (array, column group) at fault, if any.
        reason: What is wrong, without the location prefix.
    """

    def __init__(
        self, reason: str, *, path: str | Path | None = None, body: str | None = None
    ) -> None:
        self.path = None if path is None else Path(path)
        self.body = body
        self.reason = reason
        where = _where(path, None if body is None else f"body {body!r}", None)
        super().__init__(f"{where}: {reason}" if where else reason)


class ConfigError(KinidError):
    """An identification option is invalid (names the option and the valid values)."""
