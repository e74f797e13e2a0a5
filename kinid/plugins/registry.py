"""Name → class registries filled by plugins; duplicates are refused, unknown names list others."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Generic, TypeVar

from kinid.errors import DuplicateNameError, PluginError, UnknownNameError

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """A registry of plugin-provided classes of one kind.

    Args:
        kind: What is registered, for messages (``"joint type"``, ``"regularizer"``).
        key_attr: Class attribute holding the registration name.
        base: When given, registered classes must subclass it.
    """

    def __init__(self, kind: str, key_attr: str = "name", base: type | None = None) -> None:
        self.kind = kind
        self.key_attr = key_attr
        self.base = base
        self._items: dict[str, T] = {}
        self._aliases: dict[str, str] = {}
        self._origin: dict[str, str] = {}
        self.current_plugin: str = "?"

    def register(self, cls: T) -> None:
        """Add ``cls`` under its name and aliases.

        Raises:
            PluginError: ``cls`` lacks a name or has the wrong base class.
            DuplicateNameError: The name or an alias is taken.
        """
        name = getattr(cls, self.key_attr, None)
        if not isinstance(name, str) or not name:
            raise PluginError(
                f"plugin {self.current_plugin!r} registered a {self.kind} without a "
                f"{self.key_attr!r} string attribute: {cls!r}"
            )
        if self.base is not None and not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise PluginError(
                f"plugin {self.current_plugin!r} registered {self.kind} {name!r}, which is not "
                f"a subclass of {self.base.__name__}"
            )
        for key in (name, *getattr(cls, "aliases", ())):
            if key in self._items or key in self._aliases:
                owner = self._origin.get(key) or self._origin.get(self._aliases.get(key, ""), "?")
                raise DuplicateNameError(
                    self.kind,
                    key,
                    context=f"plugin {self.current_plugin!r} (already from {owner!r})",
                )
        self._items[name] = cls
        self._origin[name] = self.current_plugin
        for alias in getattr(cls, "aliases", ()):
            self._aliases[alias] = name

    def get(self, name: str, context: str = "") -> T:
        """Return the class registered as ``name`` (or an alias of it).

        Raises:
            UnknownNameError: Nothing is registered under that name; lists the valid names.
        """
        key = self._aliases.get(name, name)
        if key not in self._items:
            raise UnknownNameError(self.kind, name, self._items, context=context)
        return self._items[key]

    def for_format(self, attr: str, value: str, context: str = "") -> T:
        """Return the class that reads format name ``value``.

        ``attr`` names the tuple class attribute searched (``mjcf_types``, ``urdf_types``).

        Raises:
            UnknownNameError: No registered class reads that value; lists the values that work.
        """
        known: list[str] = []
        for cls in self._items.values():
            values = getattr(cls, attr, ())
            if value in values:
                return cls
            known.extend(values)
        raise UnknownNameError(self.kind, value, known, context=context)

    def origin(self, name: str) -> str:
        """Name of the plugin that registered ``name``."""
        return self._origin[self._aliases.get(name, name)]

    def names(self) -> list[str]:
        """Registered names (aliases excluded), sorted."""
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items or name in self._aliases

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)
