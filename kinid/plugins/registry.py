"""Name → class registries filled by plugins; unknown names list the valid ones.

A :class:`Registry` only stores and looks up: the plugin manager checks every class (complete,
named, of the right base, not a duplicate) before it adds it, and removes a plugin's classes
when the plugin is unregistered.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Generic, TypeVar

from kinid.errors import UnknownNameError
from kinid.plugins.kinds import Kind

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """The registered classes of one kind, by name, with the plugin each came from.

    Args:
        kind: The kind of class held (its key attribute, base class, messages).
    """

    def __init__(self, kind: Kind) -> None:
        self.kind = kind
        self._items: dict[str, T] = {}
        self._aliases: dict[str, str] = {}
        self._origin: dict[str, str] = {}

    def keys_of(self, cls: T) -> tuple[str, ...]:
        """The names ``cls`` would be registered under: its key, then its aliases."""
        key = self.kind.key_of(cls)
        return () if key is None else (key, *self.kind.aliases_of(cls))

    def owner(self, name: str) -> str | None:
        """The plugin that registered ``name`` (a name or an alias), or None when it is free."""
        return self._origin.get(self._aliases.get(name, name))

    def add(self, cls: T, plugin: str) -> None:
        """Add a checked class under its name and aliases, as registered by ``plugin``.

        The caller (the plugin manager) has checked that ``cls`` is valid and its names free.
        """
        name, *aliases = self.keys_of(cls)
        self._items[name] = cls
        self._origin[name] = plugin
        for alias in aliases:
            self._aliases[alias] = name

    def remove_plugin(self, plugin: str) -> None:
        """Forget every class ``plugin`` registered."""
        gone = {name for name, origin in self._origin.items() if origin == plugin}
        for name in gone:
            del self._items[name], self._origin[name]
        self._aliases = {a: n for a, n in self._aliases.items() if n not in gone}

    def get(self, name: str, context: str = "") -> T:
        """Return the class registered as ``name`` (or an alias of it).

        Raises:
            UnknownNameError: Nothing is registered under that name; lists the valid names.
        """
        key = self._aliases.get(name, name)
        if key not in self._items:
            raise UnknownNameError(self.kind.kind, name, self._items, context=context)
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
        raise UnknownNameError(self.kind.kind, value, known, context=context)

    def origin(self, name: str) -> str:
        """Name of the plugin that registered ``name`` (a name or an alias).

        Raises:
            UnknownNameError: Nothing is registered under that name.
        """
        owner = self.owner(name)
        if owner is None:
            raise UnknownNameError(self.kind.kind, name, self._items)
        return owner

    def aliases(self, name: str) -> tuple[str, ...]:
        """The aliases of the registered ``name``, sorted."""
        return tuple(sorted(a for a, n in self._aliases.items() if n == name))

    def names(self) -> list[str]:
        """Registered names (aliases excluded), sorted."""
        return sorted(self._items)

    def in_registration_order(self) -> list[T]:
        """Registered classes in the order they were registered (built-in plugins load first).

        Formats are chosen by suffix in this order where several match a file equally well.
        """
        return list(self._items.values())

    def __contains__(self, name: object) -> bool:
        return name in self._items or name in self._aliases

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)
