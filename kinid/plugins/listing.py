"""What ``kinid plugins`` shows: each plugin, what it registers by the names users type, failures.

:func:`plugin_listing` gathers the data; the CLI command only formats it (as text or JSON).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from kinid.plugins.kinds import COMMAND_LABEL, KINDS
from kinid.plugins.manager import load_plugins
from kinid.plugins.plugin_manager import KinidPluginManager

__all__ = ["Provided", "PluginEntry", "Failure", "PluginListing", "plugin_listing"]


@dataclass(frozen=True)
class Provided:
    """One thing a plugin registers."""

    label: str
    """Its kind as ``kinid plugins`` shows it: ``joint``, ``encoder``, ``regularizer``,
    ``recording-format``, ``model-format`` or ``command``."""
    name: str
    """The name users type (``--reg vae``, ``type="hinge"``, ``kinid foo``)."""
    aliases: tuple[str, ...]
    """Other names accepted for it, sorted."""
    description: str | None
    """Its one-line description, or None when it has none."""


@dataclass(frozen=True)
class PluginEntry:
    """One loaded plugin."""

    name: str
    """Plugin name: what ``KINID_DISABLE_PLUGINS`` takes (``kinid_plugins.ball``, ``screw``)."""
    builtin: bool
    """True for plugins shipped with kinid."""
    version: str | None
    """Version of the distribution that provides it (kinid's own for built-ins), if known."""
    distribution: str | None
    """Name of that distribution (None for built-ins)."""
    summary: str | None
    """One line on the plugin: its distribution's summary (None for built-ins)."""
    hooks: tuple[str, ...]
    """Hooks it implements, sorted."""
    provides: tuple[Provided, ...]
    """What it registers, by kind (in the order of :data:`kinid.plugins.kinds.KINDS`, commands
    last) then name."""


@dataclass(frozen=True)
class Failure:
    """A plugin that failed to load, or an unknown name in a plugin switch."""

    plugin: str | None
    """The plugin at fault (None for an unknown name in ``KINID_DISABLE_PLUGINS`` and such)."""
    message: str
    """The one-line error (``plugin 'x' (distribution x 1.0): failed to import: ...``)."""


@dataclass(frozen=True)
class PluginListing:
    """Everything ``kinid plugins`` reports."""

    plugins: tuple[PluginEntry, ...]
    """Loaded plugins, third-party ones first, each group by name."""
    failures: tuple[Failure, ...]
    """Plugins that failed to load (and unknown names in the switches), in loading order."""
    disable: str | None
    """The ``KINID_DISABLE_PLUGINS`` value that skips every failed plugin, if any failed."""

    def to_json(self) -> dict[str, Any]:
        """The listing as JSON-ready data (``kinid plugins --json``)."""
        return asdict(self)


def _one_line(text: str | None) -> str | None:
    lines = (text or "").strip().splitlines()
    return lines[0].strip() or None if lines else None


def _provided(pm: KinidPluginManager, name: str) -> tuple[Provided, ...]:
    out: list[Provided] = []
    for kind in KINDS:
        registry = pm.registries[kind.hook]
        for key in registry.names():
            if registry.origin(key) != name:
                continue
            cls = registry.info(key)  # a lazy class is not imported for its description
            out.append(Provided(kind.label, key, registry.aliases(key), cls.description or None))
    for command_name, command in sorted(pm.commands().items()):
        if pm.command_origin(command_name) == name:
            help_text = _one_line(command.get_short_help_str(limit=200))
            out.append(Provided(COMMAND_LABEL, command_name, (), help_text))
    return tuple(out)


def plugin_listing(include_builtin: bool = False) -> PluginListing:
    """The loaded plugins and what each registers; built-ins only with ``include_builtin``.

    Never raises for a broken plugin: plugins that failed to load are in ``failures``.
    """
    pm = load_plugins()
    entries = []
    for name, plugin in pm.list_name_plugin():
        source = pm.sources[name]
        if source.builtin and not include_builtin:
            continue
        hooks = tuple(sorted(caller.name for caller in pm.get_hookcallers(plugin) or []))
        entries.append(
            PluginEntry(
                name=name,
                builtin=source.builtin,
                version=source.version,
                distribution=source.distribution,
                summary=_one_line(source.summary),
                hooks=hooks,
                provides=_provided(pm, name),
            )
        )
    entries.sort(key=lambda entry: (entry.builtin, entry.name))
    return PluginListing(
        plugins=tuple(entries),
        failures=tuple(Failure(f.plugin, str(f)) for f in pm.failures),
        disable=pm.disable_hint(),
    )
