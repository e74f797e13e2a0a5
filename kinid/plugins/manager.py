"""Loading plugins and building the registries from them, once per process.

Built-in plugins (``BUILTIN_PLUGINS``) and third-party plugins (entry-point group ``kinid``) go
through one :class:`~kinid.plugins.plugin_manager.KinidPluginManager`, which checks each plugin
as it registers and refuses a broken one with one line naming it. The registries
(:func:`joint_types`, :func:`encoders`, :func:`regularizers`, :func:`recording_formats`,
:func:`model_formats`) and the plugin commands are filled as plugins register, so each
registration hook runs once per plugin and process (again after :func:`reset_plugin_manager`).

Plugin names are what ``kinid plugins`` shows: the module name of a built-in plugin
(``kinid_plugins.ball``), the entry-point name of a third-party one (``screw``). Environment
switches, read when the plugins are first loaded:

- ``KINID_LOAD_PLUGINS=a,b``: load only these third-party plugins (plugin or distribution
  names); set to an empty string to load none. Built-in plugins are always loaded.
- ``KINID_DISABLE_PLUGINS=a,b``: never load these (plugin names, or distribution names of
  third-party plugins).

A name in either switch that is no plugin's is reported like a broken plugin.
"""

from __future__ import annotations

import difflib
import importlib
import os
from importlib import metadata
from typing import TYPE_CHECKING

import click

from kinid.errors import (
    PluginError,
    PluginImportError,
    PluginRegistrationError,
    PluginsUnavailableError,
    UnknownNameError,
)
from kinid.plugins.plugin_manager import KinidPluginManager, PluginSource
from kinid.plugins.registry import Registry
from kinid.version import __version__

if TYPE_CHECKING:
    from kinid.identify.learning.encoder import Encoder
    from kinid.identify.learning.regularizer import Regularizer
    from kinid.model.formats.base import ModelFormat
    from kinid.model.joint_type import JointType
    from kinid.recording.format import RecordingFormat

__all__ = [
    "BUILTIN_PLUGINS",
    "ENTRY_POINT_GROUP",
    "load_plugins",
    "get_plugin_manager",
    "reset_plugin_manager",
    "joint_types",
    "encoders",
    "regularizers",
    "recording_formats",
    "model_formats",
    "plugin_commands",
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
    "kinid_plugins.smoothness",
    "kinid_plugins.recording_formats",
    "kinid_plugins.model_formats",
)

_DISABLE_VAR = "KINID_DISABLE_PLUGINS"
_LOAD_VAR = "KINID_LOAD_PLUGINS"


_pm: KinidPluginManager | None = None


def _names_from_env(var: str) -> list[str] | None:
    raw = os.environ.get(var)
    if raw is None:
        return None
    return [part.strip() for part in raw.split(",") if part.strip()]


def _unknown_switch_name(var: str, name: str, valid: set[str]) -> str:
    message = str(UnknownNameError("plugin", name, valid, var))
    builtin = f"kinid_plugins.{name}"
    close = [builtin] if builtin in valid else difflib.get_close_matches(name, valid, n=1)
    return message + (f"; did you mean {close[0]!r}?" if close else "")


def _load() -> KinidPluginManager:
    pm = KinidPluginManager()
    disabled = _names_from_env(_DISABLE_VAR) or []
    only = _names_from_env(_LOAD_VAR)
    known: set[str] = set(BUILTIN_PLUGINS)
    third_party: set[str] = set()
    failures: list[PluginError] = []
    notices: list[str] = []  # a switch naming no plugin blocks nothing: said, not fatal
    for module_name in BUILTIN_PLUGINS:
        if module_name in disabled:
            continue
        source = PluginSource(builtin=True, version=__version__)
        try:
            module = importlib.import_module(module_name)
        except Exception as exc:  # a broken plugin must say which one, not stop the CLI
            reason = f"failed to import: {type(exc).__name__}: {exc}"
            failures.append(PluginImportError(reason, plugin=module_name))
            continue
        try:
            pm.register(module, name=module_name, source=source)
        except PluginError as exc:
            failures.append(exc)
    for entry_point in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = entry_point.dist
        dist_name = dist.metadata["Name"] if dist is not None else None
        names = {entry_point.name} | ({dist_name} if dist_name else set())
        known |= names
        third_party |= names
        if names & set(disabled) or (only is not None and not names & set(only)):
            continue
        source = PluginSource(
            distribution=dist_name,
            version=dist.version if dist is not None else None,
            summary=dist.metadata.get("Summary") if dist is not None else None,
        )
        if pm.has_plugin(entry_point.name) or entry_point.name in {f.plugin for f in failures}:
            earlier = pm.sources.get(entry_point.name)
            if earlier is not None and earlier.distribution != dist_name:
                reason = f"the name is already taken by {pm.plugin_label(entry_point.name)}"
                failures.append(
                    PluginRegistrationError(
                        reason, plugin=entry_point.name, distribution=source.distribution_label
                    )
                )
            continue  # else the same distribution, found twice on sys.path
        try:
            plugin = entry_point.load()
        except Exception as exc:  # a broken plugin must say which one, not stop the CLI
            failures.append(
                PluginImportError(
                    f"failed to import {entry_point.value!r}: {type(exc).__name__}: {exc}",
                    plugin=entry_point.name,
                    distribution=source.distribution_label,
                )
            )
            continue
        try:
            pm.register(plugin, name=entry_point.name, source=source)
        except PluginError as exc:
            failures.append(exc)
    for var, names, valid in ((_DISABLE_VAR, disabled, known), (_LOAD_VAR, only, third_party)):
        for unknown in [n for n in names or () if n not in valid]:
            notices.append(_unknown_switch_name(var, unknown, valid))
    pm.disabled = [n for n in disabled if n in known]
    pm.failures = failures
    pm.notices = notices
    return pm


def load_plugins() -> KinidPluginManager:
    """The process-wide plugin manager, loading every plugin on first use; never raises.

    Plugins that failed are not registered; they are listed in ``failures``. Use this to report
    on plugins (``kinid plugins``); use :func:`get_plugin_manager` to use them.
    """
    global _pm
    if _pm is None:
        _pm = _load()
    return _pm


def get_plugin_manager() -> KinidPluginManager:
    """The process-wide plugin manager, loading every plugin on first use.

    Raises:
        PluginsUnavailableError: A plugin failed to import or was refused (one line per failure,
            then the ``KINID_DISABLE_PLUGINS`` setting that skips the broken ones).
    """
    pm = load_plugins()
    if pm.failures:
        raise PluginsUnavailableError(pm.failures, pm.disable_hint())
    return pm


def reset_plugin_manager() -> None:
    """Forget the loaded plugins and registries; the next use loads them again."""
    global _pm
    _pm = None


def joint_types() -> Registry[type[JointType]]:
    """Registry of every joint type the loaded plugins provide (key: ``type_name``)."""
    return get_plugin_manager().registries["register_joint_types"]


def encoders() -> Registry[type[Encoder]]:
    """Registry of every encoder the loaded plugins provide (key: ``name``)."""
    return get_plugin_manager().registries["register_encoders"]


def regularizers() -> Registry[type[Regularizer]]:
    """Registry of every regularizer the loaded plugins provide (key: ``name``)."""
    return get_plugin_manager().registries["register_regularizers"]


def recording_formats() -> Registry[type[RecordingFormat]]:
    """Registry of every recording format the loaded plugins provide (key: ``name``)."""
    return get_plugin_manager().registries["register_recording_formats"]


def model_formats() -> Registry[type[ModelFormat]]:
    """Registry of every model file format the loaded plugins provide (key: ``name``)."""
    return get_plugin_manager().registries["register_model_formats"]


def plugin_commands() -> dict[str, click.Command]:
    """The commands the loaded plugins add to ``kinid`` (``register_commands``), by name."""
    return get_plugin_manager().commands()
