"""Name → class registries filled by plugins; unknown names list the valid ones.

A :class:`Registry` only stores and looks up: the plugin manager checks every class (complete,
named, of the right base, not a duplicate) before it adds it, and removes a plugin's classes
when the plugin is unregistered. A class registered as a :class:`~kinid.plugins.lazy.LazyClass`
is imported, and checked, when it is first needed (:meth:`Registry.get`); until then
:meth:`Registry.info` answers its declared attributes without importing it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any, Generic, TypeVar

from kinid.errors import PluginImportError, PluginRegistrationError, UnknownNameError
from kinid.plugins.kinds import Kind
from kinid.plugins.lazy import LazyClass

__all__ = ["Registry", "PendingClass"]

T = TypeVar("T")


class PendingClass:
    """A lazily registered class not imported yet: its declared attributes, the rest by import.

    Reading an attribute the :class:`~kinid.plugins.lazy.LazyClass` declares costs nothing;
    any other attribute (a method, say) imports and checks the class first
    (:meth:`Registry.get`).
    """

    def __init__(self, registry: Registry[Any], key: str) -> None:
        self._registry = registry
        self._key = key

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        lazy = self._registry.pending(self._key)
        if lazy is not None and name in lazy.attrs:
            return lazy.attrs[name]
        return getattr(self._registry.get(self._key), name)

    def __repr__(self) -> str:
        return f"<pending {self._registry.kind.kind} {self._key!r}>"


class Registry(Generic[T]):
    """The registered classes of one kind, by name, with the plugin each came from.

    Args:
        kind: The kind of class held (its key attribute, base class, messages).
        distribution_of: The ``"NAME VERSION"`` of a plugin's distribution, for messages.
    """

    def __init__(
        self, kind: Kind, distribution_of: Callable[[str], str | None] = lambda plugin: None
    ) -> None:
        self.kind = kind
        self._distribution_of = distribution_of
        self._items: dict[str, T | LazyClass] = {}
        self._aliases: dict[str, str] = {}
        self._origin: dict[str, str] = {}

    def keys_of(self, cls: T | LazyClass) -> tuple[str, ...]:
        """The names ``cls`` would be registered under: its key, then its aliases."""
        key = self.kind.key_of(cls)
        return () if key is None else (key, *self.kind.aliases_of(cls))

    def owner(self, name: str) -> str | None:
        """The plugin that registered ``name`` (a name or an alias), or None when it is free."""
        return self._origin.get(self._aliases.get(name, name))

    def add(self, cls: T | LazyClass, plugin: str) -> None:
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
        """Return the class registered as ``name`` (or an alias of it), importing a lazy one.

        Raises:
            UnknownNameError: Nothing is registered under that name; lists the valid names.
            PluginImportError: A lazy class's module fails to import.
            PluginRegistrationError: A lazy class, once imported, is not a valid class of its
                kind or differs from what it declared.
        """
        key = self._key(name, context)
        item = self._items[key]
        if isinstance(item, LazyClass):
            item = self._import(key, item)
        return item

    def info(self, name: str, context: str = "") -> T | PendingClass:
        """The class registered as ``name``, or a :class:`PendingClass` while it is not imported.

        Raises:
            UnknownNameError: Nothing is registered under that name; lists the valid names.
        """
        key = self._key(name, context)
        return (
            PendingClass(self, key) if isinstance(self._items[key], LazyClass) else self._items[key]
        )

    def pending(self, name: str) -> LazyClass | None:
        """The lazy class registered as ``name`` while it is not imported, else None."""
        item = self._items.get(self._aliases.get(name, name))
        return item if isinstance(item, LazyClass) else None

    def for_format(self, attr: str, value: str, context: str = "") -> T | PendingClass:
        """Return the class (:meth:`info`) that reads format name ``value``.

        ``attr`` names the tuple class attribute searched (``mjcf_types``, ``urdf_types``); a lazy
        class that does not declare it is imported to read it.

        Raises:
            UnknownNameError: No registered class reads that value; lists the values that work.
        """
        known: list[str] = []
        for key in list(self._items):
            info = self.info(key)
            values = getattr(info, attr, ())
            if value in values:
                return info
            known.extend(values)
        raise UnknownNameError(self.kind.kind, value, known, context=context)

    def _key(self, name: str, context: str) -> str:
        key = self._aliases.get(name, name)
        if key not in self._items:
            raise UnknownNameError(self.kind.kind, name, self._items, context=context)
        return key

    def _import(self, key: str, lazy: LazyClass) -> T:
        plugin = self._origin[key]
        where = f"{self.kind.kind} {key!r}"
        try:
            cls = lazy.load()
        except Exception as exc:  # a broken plugin must say which one
            raise PluginImportError(
                f"{where}: failed to import {lazy.path!r}: {type(exc).__name__}: {exc}",
                plugin=plugin,
                distribution=self._distribution_of(plugin),
            ) from exc
        if not isinstance(cls, type):
            problems = [f"({lazy.path}) is not a class ({type(cls).__name__})"]
        else:
            problems = self.kind.class_problems(cls, lazy)
        if problems:
            raise PluginRegistrationError(
                f"{where} {', '.join(problems)}",
                plugin=plugin,
                distribution=self._distribution_of(plugin),
            )
        if self._items.get(key) is lazy:
            self._items[key] = cls  # type: ignore[assignment]
        return cls  # type: ignore[return-value]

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
        Lazy classes are imported.
        """
        return [self.get(key) for key in list(self._items)]

    def __contains__(self, name: object) -> bool:
        return name in self._items or name in self._aliases

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)
