"""What each kind of plugin contribution must be: one table, checked when a plugin registers.

Every registration hook (``register_joint_types(register)``...) fills one registry. Its entry in
:data:`KINDS` says which base class the registered classes subclass, which class attribute is
their registry key, how ``kinid plugins`` labels them, and any checks beyond "complete, named,
of the right base class". The base classes are named by import path and imported only to check a
class (those of joint types, encoders and regularizers import torch).

A :class:`~kinid.plugins.lazy.LazyClass` is checked in two steps: when it registers, its path
and the names it declares (:meth:`Kind.problems`); when its class is imported, the class as any
other, and its declared attributes against the class's own (:meth:`Kind.class_problems`).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass

from kinid.plugins.lazy import LazyClass

__all__ = ["Kind", "KINDS", "COMMAND_HOOK", "COMMAND_LABEL"]

COMMAND_HOOK = "register_commands"
"""The hook that adds CLI commands (``register_commands(cli)``); commands are click objects, not
classes, so they have no :class:`Kind`."""
COMMAND_LABEL = "command"
"""How ``kinid plugins`` labels a plugin command."""


@dataclass(frozen=True)
class Kind:
    """One kind of registered class and what is required of it."""

    kind: str
    """Name used in messages (``joint type``, ``recording format``)."""
    label: str
    """Word ``kinid plugins`` puts before the name users type (``joint``, ``model-format``)."""
    hook: str
    """Registration hook whose ``register(cls)`` fills this kind's registry."""
    base_path: str
    """``module:Name`` of the base class every registered class must subclass (exported as
    ``kinid.<Name>``)."""
    key: str
    """Class attribute holding the registry key (``name``, ``type_name``)."""
    extra_checks: tuple[Callable[[type], list[str]], ...] = ()
    """Further checks of a complete, named class of the right base; each returns problems."""
    alias_attr: str | None = None
    """Class attribute holding further names the registry accepts (``aliases``), if any."""

    @property
    def base_name(self) -> str:
        """The base class's name (``JointType``), without importing it."""
        return self.base_path.rpartition(":")[2]

    def base(self) -> type:
        """The base class (imported)."""
        module, _, name = self.base_path.partition(":")
        return getattr(importlib.import_module(module), name)

    def key_of(self, cls: object) -> str | None:
        """The registry key of ``cls``, or None when it has no non-empty string one."""
        if isinstance(cls, LazyClass):
            value = cls.attrs.get(self.key)
        else:
            value = getattr(cls, self.key, None) if isinstance(cls, type) else None
        return value if isinstance(value, str) and value else None

    def aliases_of(self, cls: object) -> tuple[str, ...]:
        """The other names ``cls`` is registered under (none when the kind has no aliases)."""
        if self.alias_attr is None:
            return ()
        if isinstance(cls, LazyClass):
            return tuple(cls.attrs.get(self.alias_attr, ()))
        return tuple(getattr(cls, self.alias_attr))

    def problems(self, cls: object) -> list[str]:
        """Why ``cls`` (a class or a :class:`LazyClass`) cannot be registered (empty if it can).

        Each problem is a phrase that follows the class's description in a message, e.g.
        ``does not implement to_mjcf, to_urdf``. A lazy class is checked without importing it.
        """
        if isinstance(cls, LazyClass):
            problems = [p for p in (cls.path_problem(),) if p is not None]
            if self.key_of(cls) is None:
                problems.append(f"declares no {self.key!r} (a non-empty string)")
            problems.extend(self._alias_problems(cls.attrs.get(self.alias_attr or "", ())))
            return problems
        if not isinstance(cls, type):
            return [f"is not a class ({type(cls).__name__})"]
        return self.class_problems(cls)

    def class_problems(self, cls: type, declared: LazyClass | None = None) -> list[str]:
        """Why the class ``cls`` cannot be registered; ``declared``: the lazy class it came from."""
        if not issubclass(cls, self.base()):
            where = f"{cls.__module__}.{cls.__qualname__}"
            return [f"({where}) is not a subclass of kinid.{self.base_name}"]
        if self.key_of(cls) is None:
            return [f"has no {self.key!r} (a non-empty string class attribute)"]
        problems = []
        if inspect.isabstract(cls):
            missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
            problems.append(f"does not implement {missing}")
        if self.alias_attr is not None:
            problems.extend(self._alias_problems(getattr(cls, self.alias_attr)))
        for check in self.extra_checks:
            problems.extend(check(cls))
        if declared is not None:
            problems.extend(declared.mismatches(cls))
        return problems

    def _alias_problems(self, aliases: object) -> list[str]:
        if self.alias_attr is None or (
            isinstance(aliases, tuple | list) and all(isinstance(a, str) and a for a in aliases)
        ):
            return []
        return [f"has {self.alias_attr} = {aliases!r}; it must be a tuple of names"]

    def describe(self, cls: object) -> str:
        """``joint type 'screw'`` (or the class path when the class has no key), for messages."""
        key = self.key_of(cls)
        if key is not None:
            return f"{self.kind} {key!r}"
        if isinstance(cls, LazyClass):
            return f"{self.kind} {cls.path}"
        where = f"{cls.__module__}.{cls.__qualname__}" if isinstance(cls, type) else repr(cls)
        return f"{self.kind} {where}"


def _joint_dofs(cls: type) -> list[str]:
    ndof = getattr(cls, "ndof", None)
    if not isinstance(ndof, int) or isinstance(ndof, bool) or ndof < 0:
        return [f"has ndof = {ndof!r}; it must be a non-negative int"]
    suffixes = cls.dof_suffixes
    if ndof > 0 and not cls.floating and len(suffixes) != ndof:
        return [f"has {len(suffixes)} dof_suffixes {tuple(suffixes)!r} for ndof = {ndof}"]
    return []


def _joint_line_edits(cls: type) -> list[str]:
    """A type that reports lines must let the stages edit them (set_line, flip_sense)."""
    from kinid.model.joint_type import JointType  # imported with the class checked

    if cls.lines is JointType.lines:
        return []
    missing = [
        name
        for name in ("set_line", "flip_sense")
        if getattr(cls, name) is getattr(JointType, name)
    ]
    if missing:
        return [f"implements lines() but not {', '.join(missing)} (the stages edit its lines)"]
    return []


def _format_suffixes(cls: type) -> list[str]:
    bad = [s for s in cls.suffixes if not (isinstance(s, str) and s[:1] == "." and s == s.lower())]
    if bad:
        return [f"has suffixes {bad!r}; each must be lower case and start with '.'"]
    return []


KINDS: tuple[Kind, ...] = (
    Kind(
        "joint type",
        "joint",
        "register_joint_types",
        "kinid.model.joint_type:JointType",
        "type_name",
        (_joint_dofs, _joint_line_edits),
        alias_attr="aliases",
    ),
    Kind(
        "encoder", "encoder", "register_encoders", "kinid.identify.learning.encoder:Encoder", "name"
    ),
    Kind(
        "regularizer",
        "regularizer",
        "register_regularizers",
        "kinid.identify.learning.regularizer:Regularizer",
        "name",
    ),
    Kind(
        "recording format",
        "recording-format",
        "register_recording_formats",
        "kinid.recording.format:RecordingFormat",
        "name",
        (_format_suffixes,),
    ),
    Kind(
        "model format",
        "model-format",
        "register_model_formats",
        "kinid.model.formats.base:ModelFormat",
        "name",
        (_format_suffixes,),
    ),
)
"""Every kind of registered class, in the order ``kinid plugins`` lists them."""
