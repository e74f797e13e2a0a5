"""A class registered by its import path, imported when it is first used.

A registration hook may pass ``register`` a :class:`LazyClass` instead of a class: the module
that defines the class (and what it imports: torch, for a joint type or an encoder) is then only
imported when the class is first needed, so ``kinid plugins``, ``kinid data`` or ``kinid show``
run without it. The attributes given beside the path are what the registry and the model
readers ask before that (the registry key, ``aliases``, ``description``, ``mjcf_types``...);
asking any other attribute imports the class. When the class is imported, it is checked like a
class registered directly, and each declared attribute must equal the class's own::

    @kinid.hookimpl
    def register_joint_types(register):
        register(kinid.LazyClass("kinid_screw_impl:ScrewJoint", type_name="screw", ndof=1))
"""

from __future__ import annotations

import importlib
import re
from typing import Any

__all__ = ["LazyClass"]

_PATH = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


def _same(a: object, b: object) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return tuple(a) == tuple(b)
    return a == b


class LazyClass:
    """A class named by ``"module:QualName"``, with the attributes known before it is imported.

    Args:
        path: Where the class is: its module's dotted name, a colon, its qualified name.
        **attrs: Class attributes known without importing it; the registry key (``name`` or
            ``type_name``) is required.
    """

    def __init__(self, path: str, **attrs: Any) -> None:
        self.path = path
        self.attrs: dict[str, Any] = dict(attrs)

    def __repr__(self) -> str:
        return f"LazyClass({self.path!r})"

    def path_problem(self) -> str | None:
        """Why ``path`` cannot name a class (None when it can)."""
        if isinstance(self.path, str) and _PATH.match(self.path):
            return None
        return f"has path {self.path!r}; expected 'package.module:ClassName'"

    def load(self) -> object:
        """Import the module and return what ``path`` names (not checked; see the registry).

        Raises:
            Exception: Whatever importing the module raises; AttributeError when it has no
                such name.
        """
        module_name, _, qualname = self.path.partition(":")
        value: object = importlib.import_module(module_name)
        for part in qualname.split("."):
            value = getattr(value, part)
        return value

    def mismatches(self, cls: type) -> list[str]:
        """Declared attributes that differ from ``cls``'s own, as phrases for a message."""
        missing = object()
        out = []
        for name, declared in self.attrs.items():
            actual = getattr(cls, name, missing)
            if actual is missing:
                out.append(f"declares {name} = {declared!r}, which the class does not have")
            elif not _same(actual, declared):
                out.append(f"declares {name} = {declared!r}, but the class has {actual!r}")
        return out
