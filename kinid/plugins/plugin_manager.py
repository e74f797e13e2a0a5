"""The plugin manager class: it checks each plugin as it registers and fills the registries.

:class:`KinidPluginManager` is a :class:`pluggy.PluginManager` whose ``register`` also runs the
plugin's registration hooks once, checks everything they register against the table in
:mod:`kinid.plugins.kinds` (complete, named, of the right base class, not a name an earlier plugin
took) and refuses the whole plugin with one line naming it when anything is wrong.
:mod:`kinid.plugins.manager` builds the process-wide instance.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any

import click
import pluggy

from kinid import hookspecs
from kinid.errors import PluginError, PluginRegistrationError
from kinid.plugins.kinds import COMMAND_HOOK, KINDS, Kind
from kinid.plugins.registry import Registry

__all__ = ["PluginSource", "KinidPluginManager"]


@dataclass(frozen=True)
class PluginSource:
    """Where a registered plugin comes from."""

    builtin: bool = False
    """True for plugins shipped with kinid (``BUILTIN_PLUGINS``)."""
    distribution: str | None = None
    """Name of the installed distribution that provides it (third-party plugins)."""
    version: str | None = None
    """Version of that distribution (kinid's own for built-ins), if known."""
    summary: str | None = None
    """The distribution's one-line summary, if any."""

    @property
    def distribution_label(self) -> str | None:
        """``"NAME VERSION"`` of the distribution, for messages; None for built-ins."""
        if self.builtin or self.distribution is None:
            return None
        return f"{self.distribution} {self.version}" if self.version else self.distribution


@dataclass(frozen=True)
class _Command:
    command: click.Command
    plugin: str


class KinidPluginManager(pluggy.PluginManager):
    """A pluggy plugin manager that checks plugins and fills the registries as they register.

    Attributes:
        registries: One registry per kind in :data:`kinid.plugins.kinds.KINDS`, by hook name.
        sources: Where each registered plugin comes from, by plugin name.
        failures: The plugins refused while loading, in loading order; filled by
            :func:`kinid.plugins.manager.load_plugins`.
        notices: Warnings that block nothing: names in ``KINID_DISABLE_PLUGINS`` or
            ``KINID_LOAD_PLUGINS`` that are no plugin's (with the nearest name).
        disabled: The names ``KINID_DISABLE_PLUGINS`` gave, that are some plugin's.
    """

    def __init__(self) -> None:
        super().__init__(hookspecs.PROJECT_NAME)
        self.add_hookspecs(hookspecs)
        self.registries: dict[str, Registry[Any]] = {
            kind.hook: Registry(kind, self._distribution_of) for kind in KINDS
        }
        self.sources: dict[str, PluginSource] = {}
        self.failures: list[PluginError] = []
        self.notices: list[str] = []
        self.disabled: list[str] = []
        self._commands: dict[str, _Command] = {}

    def register(  # type: ignore[override]
        self, plugin: object, name: str | None = None, source: PluginSource | None = None
    ) -> str | None:
        """Register ``plugin``, run its registration hooks and add what it registers.

        Args:
            plugin: A module or object with ``@kinid.hookimpl`` functions.
            name: Its plugin name (pluggy's canonical name when None).
            source: Where it comes from (a throwaway third-party plugin when None).

        Returns:
            The plugin name, or None when that name is blocked.

        Raises:
            PluginRegistrationError: A hook it implements does not exist, or something it
                registers is invalid or already registered; the plugin is then not registered.
        """
        plugin_name = name or self.get_canonical_name(plugin)
        source = source or PluginSource()
        self._check_hook_names(plugin, plugin_name, source)
        try:
            registered = super().register(plugin, plugin_name)
        except pluggy.PluginValidationError as exc:
            reason = "; ".join(line.strip() for line in str(exc).splitlines()[1:] if line.strip())
            raise PluginRegistrationError(
                reason or str(exc), plugin=plugin_name, distribution=source.distribution_label
            ) from exc
        if registered is None:
            return None
        self.sources[plugin_name] = source
        try:
            staged, commands = self._run_registration_hooks(plugin_name)
            problems = self._problems(staged, commands)
            if problems:
                raise PluginRegistrationError(
                    "; ".join(problems), plugin=plugin_name, distribution=source.distribution_label
                )
        except BaseException:
            del self.sources[plugin_name]
            super().unregister(plugin, plugin_name)
            raise
        for kind, classes in staged:
            for cls in classes:
                self.registries[kind.hook].add(cls, plugin_name)
        for command_name, command in commands.items():
            self._commands[command_name] = _Command(command, plugin_name)
        return plugin_name

    def unregister(self, plugin: object | None = None, name: str | None = None) -> Any | None:
        """Unregister a plugin and forget everything it registered."""
        if name is None and plugin is not None:
            name = self.get_name(plugin)
        removed = super().unregister(plugin, name)
        if name is not None and removed is not None:
            for registry in self.registries.values():
                registry.remove_plugin(name)
            self._commands = {k: c for k, c in self._commands.items() if c.plugin != name}
            self.sources.pop(name, None)
        return removed

    def plugin_label(self, name: str) -> str:
        """``built-in plugin kinid_plugins.ball`` or ``plugin 'screw' (distribution ...)``."""
        source = self.sources.get(name, PluginSource())
        if source.builtin:
            return f"built-in plugin {name}"
        dist = source.distribution_label
        return f"plugin {name!r}" + (f" (distribution {dist})" if dist else "")

    def commands(self) -> dict[str, click.Command]:
        """The commands plugins added through ``register_commands``, by name."""
        return {name: entry.command for name, entry in self._commands.items()}

    def command_origin(self, name: str) -> str:
        """The plugin that added command ``name``."""
        return self._commands[name].plugin

    def disable_hint(self) -> str | None:
        """The ``KINID_DISABLE_PLUGINS`` value that also skips every plugin that failed."""
        broken = [f.plugin for f in self.failures if f.plugin is not None]
        if not broken:
            return None
        return ",".join(dict.fromkeys([*self.disabled, *broken]))

    def _distribution_of(self, plugin: str) -> str | None:
        source = self.sources.get(plugin)
        return None if source is None else source.distribution_label

    def _spec_names(self) -> list[str]:
        return sorted(
            name
            for name, caller in vars(self.hook).items()
            if not name.startswith("_") and caller.has_spec()
        )

    def _check_hook_names(self, plugin: object, plugin_name: str, source: PluginSource) -> None:
        specs = self._spec_names()
        problems = []
        for attr in dir(plugin):
            opts = self.parse_hookimpl_opts(plugin, attr)
            if opts is None:
                continue
            hook_name = opts.get("specname") or attr
            if hook_name in specs or opts.get("optionalhook"):
                continue
            close = difflib.get_close_matches(hook_name, specs, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"hooks: {', '.join(specs)}"
            problems.append(f"implements hook {hook_name!r}, which does not exist; {hint}")
        if problems:
            raise PluginRegistrationError(
                "; ".join(problems), plugin=plugin_name, distribution=source.distribution_label
            )

    def _impls(self, hook_name: str, plugin_name: str) -> list[pluggy.HookImpl]:
        caller = getattr(self.hook, hook_name)
        return [
            impl
            for impl in caller.get_hookimpls()
            if impl.plugin_name == plugin_name and not (impl.hookwrapper or impl.wrapper)
        ]

    def _run_registration_hooks(
        self, plugin_name: str
    ) -> tuple[list[tuple[Kind, list[object]]], dict[str, click.Command]]:
        staged: list[tuple[Kind, list[object]]] = []
        for kind in KINDS:
            classes: list[object] = []
            for impl in self._impls(kind.hook, plugin_name):
                self._call(kind.hook, impl, plugin_name, register=classes.append)
            staged.append((kind, classes))
        commands: dict[str, click.Command] = {}
        for impl in self._impls(COMMAND_HOOK, plugin_name):
            group = click.Group()
            self._call(COMMAND_HOOK, impl, plugin_name, cli=group)
            commands.update(group.commands)
        return staged, commands

    def _call(self, hook: str, impl: pluggy.HookImpl, plugin_name: str, **kwargs: Any) -> None:
        try:
            impl.function(**{k: v for k, v in kwargs.items() if k in impl.argnames})
        except Exception as exc:  # a plugin's own bug must name the plugin
            source = self.sources.get(plugin_name, PluginSource())
            raise PluginRegistrationError(
                f"its {hook} hook raised {type(exc).__name__}: {exc}",
                plugin=plugin_name,
                distribution=source.distribution_label,
            ) from exc

    def _problems(
        self,
        staged: list[tuple[Kind, list[object]]],
        commands: dict[str, click.Command],
    ) -> list[str]:
        problems: list[str] = []
        for kind, classes in staged:
            registry = self.registries[kind.hook]
            mine: dict[str, object] = {}
            for cls in classes:
                found = kind.problems(cls)
                if found:
                    problems.append(f"{kind.describe(cls)} {', '.join(found)}")
                    continue
                for key in registry.keys_of(cls):
                    owner = registry.owner(key)
                    if owner is not None:
                        problems.append(
                            f"{kind.kind} {key!r} is already registered by "
                            f"{self.plugin_label(owner)}"
                        )
                    elif key in mine:
                        problems.append(f"{kind.kind} {key!r} is registered twice")
                    mine[key] = cls
        for command_name in commands:
            if command_name in self._commands:
                owner = self._commands[command_name].plugin
                problems.append(
                    f"command {command_name!r} is already registered by {self.plugin_label(owner)}"
                )
        return problems
