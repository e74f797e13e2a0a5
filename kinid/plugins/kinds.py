"""What each kind of plugin contribution must be: one table, checked when a plugin registers.

Every registration hook (``register_joint_types(register)``...) fills one registry. Its entry in
:data:`KINDS` says which base class the registered classes subclass, which class attribute is
their registry key, how ``kinid plugins`` labels them, and any checks beyond "complete, named,
of the right base class".
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass

from kinid.identify.learning.encoder import Encoder
from kinid.identify.learning.regularizer import Regularizer
from kinid.model.formats.base import ModelFormat
from kinid.model.joint_type import JointType
from kinid.recording.format import RecordingFormat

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
    base: type
    """Base class every registered class must subclass (exported as ``kinid.<name>``)."""
    key: str
    """Class attribute holding the registry key (``name``, ``type_name``)."""
    extra_checks: tuple[Callable[[type], list[str]], ...] = ()
    """Further checks of a complete, named class of the right base; each returns problems."""
    alias_attr: str | None = None
    """Class attribute holding further names the registry accepts (``aliases``), if any."""

    def key_of(self, cls: object) -> str | None:
        """The registry key of ``cls``, or None when it has no non-empty string one."""
        value = getattr(cls, self.key, None) if isinstance(cls, type) else None
        return value if isinstance(value, str) and value else None

    def aliases_of(self, cls: type) -> tuple[str, ...]:
        """The other names ``cls`` is registered under (none when the kind has no aliases)."""
        return () if self.alias_attr is None else tuple(getattr(cls, self.alias_attr))

    def problems(self, cls: object) -> list[str]:
        """Why ``cls`` cannot be registered as this kind (empty when it can).

        Each problem is a phrase that follows the class's description in a message, e.g.
        ``does not implement to_mjcf, to_urdf``.
        """
        if not isinstance(cls, type):
            return [f"is not a class ({type(cls).__name__})"]
        if not issubclass(cls, self.base):
            where = f"{cls.__module__}.{cls.__qualname__}"
            return [f"({where}) is not a subclass of kinid.{self.base.__name__}"]
        if self.key_of(cls) is None:
            return [f"has no {self.key!r} (a non-empty string class attribute)"]
        problems = []
        if inspect.isabstract(cls):
            missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
            problems.append(f"does not implement {missing}")
        if self.alias_attr is not None:
            aliases = getattr(cls, self.alias_attr)
            if not isinstance(aliases, tuple | list) or not all(
                isinstance(a, str) and a for a in aliases
            ):
                problems.append(f"has {self.alias_attr} = {aliases!r}; it must be a tuple of names")
        for check in self.extra_checks:
            problems.extend(check(cls))
        return problems

    def describe(self, cls: object) -> str:
        """``joint type 'screw'`` (or the class path when the class has no key), for messages."""
        key = self.key_of(cls)
        if key is not None:
            return f"{self.kind} {key!r}"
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
        JointType,
        "type_name",
        (_joint_dofs, _joint_line_edits),
        alias_attr="aliases",
    ),
    Kind("encoder", "encoder", "register_encoders", Encoder, "name"),
    Kind("regularizer", "regularizer", "register_regularizers", Regularizer, "name"),
    Kind(
        "recording format",
        "recording-format",
        "register_recording_formats",
        RecordingFormat,
        "name",
        (_format_suffixes,),
    ),
    Kind(
        "model format",
        "model-format",
        "register_model_formats",
        ModelFormat,
        "name",
        (_format_suffixes,),
    ),
)
"""Every kind of registered class, in the order ``kinid plugins`` lists them."""
