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
    "PluginImportError",
    "PluginRegistrationError",
    "PluginsUnavailableError",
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
    """A plugin is broken: a bad registration, a misspelled hook, a failing import.

    The message is one line that names the plugin (and, for an installed one, its distribution)
    and what is wrong: ``plugin 'screw' (distribution kinid-screw 0.1): joint type 'screw' does
    not implement to_mjcf, to_urdf``.

    Attributes:
        plugin: Name of the plugin at fault (what ``KINID_DISABLE_PLUGINS`` takes), if any.
        distribution: ``"NAME VERSION"`` of the distribution that provides it, if known.
        reason: What is wrong, without the plugin prefix.
    """

    def __init__(
        self, reason: str, *, plugin: str | None = None, distribution: str | None = None
    ) -> None:
        self.plugin = plugin
        self.distribution = distribution
        self.reason = reason
        if plugin is None:
            super().__init__(reason)
            return
        where = f"plugin {plugin!r}" + (f" (distribution {distribution})" if distribution else "")
        super().__init__(f"{where}: {reason}")


class PluginImportError(PluginError):
    """A plugin module (built-in or entry point) raised while it was imported."""


class PluginRegistrationError(PluginError):
    """A plugin was refused when it registered.

    It implements a hook that does not exist, registers a class that is incomplete, unnamed or of
    the wrong base class, or a name another plugin already registers.
    """


class PluginsUnavailableError(PluginError):
    """One or more plugins failed to load, so the registries are not trustworthy.

    The message has one line per failure, then the ``KINID_DISABLE_PLUGINS=...`` setting that
    skips the plugins at fault.

    Attributes:
        failures: The individual errors, in loading order.
        disable: The ``KINID_DISABLE_PLUGINS`` value that skips every failed plugin (keeping the
            ones already disabled), or None when no failure is a plugin's own.
    """

    def __init__(self, failures: list[PluginError], disable: str | None) -> None:
        self.failures = list(failures)
        self.disable = disable
        lines = [str(failure) for failure in self.failures]
        if disable is not None:
            broken = sum(failure.plugin is not None for failure in self.failures)
            lines.append(self.skip_line(disable, broken))
        super().__init__("\n".join(lines))

    @staticmethod
    def skip_line(disable: str, broken: int) -> str:
        """The line that tells how to skip ``broken`` failed plugins."""
        return f"to skip {'it' if broken == 1 else 'them'}, set KINID_DISABLE_PLUGINS={disable}"


class DataError(KinidError):
    """A recording is unreadable or its content is unusable.

    Attributes:
        path: The data file at fault, if any.
        body: The body (array, column group) at fault, if any.
        joint: The joint reading at fault, if any.
        reason: What is wrong, without the location prefix.
    """

    def __init__(
        self,
        reason: str,
        *,
        path: str | Path | None = None,
        body: str | None = None,
        joint: str | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.body = body
        self.joint = joint
        self.reason = reason
        element = None if body is None else f"body {body!r}"
        if joint is not None:
            element = f"joint reading {joint!r}"
        where = _where(path, element, None)
        super().__init__(f"{where}: {reason}" if where else reason)


class ConfigError(KinidError):
    """An identification option is invalid (names the option and the valid values)."""
