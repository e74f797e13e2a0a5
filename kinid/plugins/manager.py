"""Loading plugins and building the registries from them.

Built-in plugins (``BUILTIN_PLUGINS``) and third-party plugins (entry-point group ``kinid``) go
through one :class:`pluggy.PluginManager`. Environment switches:

- ``KINID_LOAD_PLUGINS=a,b``: load only these third-party plugins (entry-point or distribution
  names); set to an empty string to load none.
- ``KINID_DISABLE_PLUGINS=a,b``: never load these (built-in module names such as
  ``kinid_plugins.ball`` or third-party names).
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from importlib import metadata

import pluggy

from kinid import hookspecs
from kinid.errors import PluginError
from kinid.plugins.registry import Registry
from kinid.version import __version__

__all__ = [
    "BUILTIN_PLUGINS",
    "ENTRY_POINT_GROUP",
    "PluginInfo",
    "get_plugin_manager",
    "reset_plugin_manager",
    "list_plugins",
    "joint_types",
    "encoders",
    "regularizers",
]

ENTRY_POINT_GROUP = "kinid"

BUILTIN_PLUGINS: tuple[str, ...] = (
    "kinid_plugins.revolute",
    "kinid_plugins.prismatic",
    "kinid_plugins.fixed",
    "kinid_plugins.ball",
    "kinid_plugins.free",
    "kinid_plugins.mlp",
    "kinid_plugins.direct",
    "kinid_plugins.regularizers",
)


@dataclass(frozen=True)
class PluginInfo:
    """What ``kinid plugins`` shows about one loaded plugin."""

    name: str
    """Registered plugin name (module name for built-ins, entry-point name otherwise)."""
    hooks: tuple[str, ...]
    """Hooks the plugin implements."""
    version: str | None
    """Version of the distribution that provides it (kinid's own for built-ins)."""
    builtin: bool
    """True for plugins shipped with kinid."""


_pm: pluggy.PluginManager | None = None
_dist_versions: dict[str, str] = {}


def _names_from_env(var: str) -> set[str] | None:
    raw = os.environ.get(var)
    if raw is None:
        return None
    return {part.strip() for part in raw.split(",") if part.strip()}


def get_plugin_manager() -> pluggy.PluginManager:
    """The process-wide plugin manager, loading every plugin on first use.

    Raises:
        PluginError: A plugin fails to import or implements a hook that does not exist.
    """
    global _pm
    if _pm is not None:
        return _pm
    pm = pluggy.PluginManager(hookspecs.PROJECT_NAME)
    pm.add_hookspecs(hookspecs)
    disabled = _names_from_env("KINID_DISABLE_PLUGINS") or set()
    only = _names_from_env("KINID_LOAD_PLUGINS")
    for module_name in BUILTIN_PLUGINS:
        if module_name in disabled:
            continue
        pm.register(importlib.import_module(module_name), name=module_name)
    for entry_point in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = entry_point.dist
        dist_name = dist.metadata["Name"] if dist is not None else None
        names = {entry_point.name, dist_name}
        if names & disabled or (only is not None and not names & only):
            continue
        if pm.has_plugin(entry_point.name):
            continue
        try:
            plugin = entry_point.load()
        except Exception as exc:  # a broken third-party plugin must say which one
            raise PluginError(f"plugin {entry_point.name!r} failed to load: {exc}") from exc
        pm.register(plugin, name=entry_point.name)
        if dist is not None:
            _dist_versions[entry_point.name] = dist.version
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(str(exc)) from exc
    _pm = pm
    return pm


def reset_plugin_manager() -> None:
    """Forget the loaded plugins; the next :func:`get_plugin_manager` loads them again."""
    global _pm
    _pm = None
    _dist_versions.clear()


def list_plugins(include_builtin: bool = False) -> list[PluginInfo]:
    """The loaded plugins, third-party first-class; built-ins only with ``include_builtin``."""
    pm = get_plugin_manager()
    infos = []
    for name, plugin in pm.list_name_plugin():
        builtin = name in BUILTIN_PLUGINS
        if builtin and not include_builtin:
            continue
        hooks = tuple(sorted(caller.name for caller in pm.get_hookcallers(plugin) or []))
        version = __version__ if builtin else _dist_versions.get(name)
        infos.append(PluginInfo(name=name, hooks=hooks, version=version, builtin=builtin))
    return sorted(infos, key=lambda info: (info.builtin, info.name))


def _build(kind: str, hook_name: str, base: type | None, key_attr: str) -> Registry:
    pm = get_plugin_manager()
    registry: Registry = Registry(kind, key_attr=key_attr, base=base)
    hook = getattr(pm.hook, hook_name)
    for impl in reversed(hook.get_hookimpls()):  # registration order
        registry.current_plugin = impl.plugin_name
        impl.function(register=registry.register)
    registry.current_plugin = "?"
    return registry


def joint_types() -> Registry:
    """Registry of every joint type provided by the loaded plugins."""
    from kinid.model.joint_type import JointType

    return _build("joint type", "register_joint_types", JointType, "type_name")


def encoders() -> Registry:
    """Registry of every encoder provided by the loaded plugins."""
    from kinid.identify.encoder import Encoder

    return _build("encoder", "register_encoders", Encoder, "name")


def regularizers() -> Registry:
    """Registry of every regularizer provided by the loaded plugins."""
    from kinid.identify.regularizer import Regularizer

    return _build("regularizer", "register_regularizers", Regularizer, "name")
