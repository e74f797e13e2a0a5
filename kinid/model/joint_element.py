"""What a model reader hands a joint type: the joint's whole element in the file.

URDF and MJCF readers fill the fields every joint has (name, axis, pos, ref, range) into a
:class:`kinid.JointSpec`, then call :meth:`kinid.JointType.read_spec` with a
:class:`JointElement`, from which a joint type reads what only it understands: an attribute
(``pitch="0.01"``), a child element (URDF ``<limit>``, ``<dynamics>``, ``<mimic>``, or one of its
own such as ``<axis2>``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kinid.errors import ModelFileError

__all__ = ["JointElement", "URDF", "MJCF"]

URDF = "urdf"
""":attr:`JointElement.format` of a URDF ``<joint>``."""
MJCF = "mjcf"
""":attr:`JointElement.format` of an MJCF ``<joint>`` / ``<freejoint>``."""


@dataclass(frozen=True, eq=False)
class JointElement(Mapping[str, str]):
    """A joint's element in a model file, as :meth:`kinid.JointType.read_spec` receives it.

    It also reads as the mapping of :attr:`attrs` (``element["pitch"]``, ``"pitch" in
    element``, ``element.get("pitch")``), so a plugin written for the attribute dict that
    ``read_spec`` took before keeps working.
    """

    format: str
    """``"urdf"`` or ``"mjcf"``."""
    element: Any
    """The lxml element (``<joint>``); its children are the joint's child elements."""
    attrs: Mapping[str, str]
    """The element's attributes as strings; for MJCF after its ``<default>`` classes are
    applied (an attribute a class sets is here even when the element does not repeat it)."""
    path: str | None = None
    """The file, for messages."""
    frame: np.ndarray = field(default_factory=lambda: np.eye(4))
    """``(4, 4)``: maps coordinates written in the element to the frame the joint acts in (an
    MJCF ``<frame>`` around the joint; the identity for URDF, whose ``<axis>`` is already in
    that frame). The reader has applied it to ``JointSpec.axis`` and ``pos``; apply it to any
    other vector the type reads."""
    degrees: bool = False
    """Whether angles written in the element are degrees (MJCF ``<compiler angle="degree">``);
    the reader has converted ``JointSpec.ref`` and ``range``; see :meth:`angle`."""

    def __getitem__(self, key: str) -> str:
        return self.attrs[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.attrs)

    def __len__(self) -> int:
        return len(self.attrs)

    def children(self, tag: str) -> list[Any]:
        """The child elements called ``tag``, in file order (``[]`` when there is none)."""
        return [child for child in self.element if child.tag == tag]

    def child(self, tag: str) -> Any | None:
        """The first child element called ``tag``, or None."""
        found = self.children(tag)
        return found[0] if found else None

    def angle(self, value: float) -> float:
        """An angle as written in the element, in radians."""
        return float(value) * math.pi / 180.0 if self.degrees else float(value)

    def error(self, reason: str, element: Any | None = None) -> ModelFileError:
        """A :class:`kinid.ModelFileError` naming the file, the joint and the line.

        Args:
            reason: What is wrong.
            element: A child element at fault (its tag and line are named); the joint itself
                when None.
        """
        target = self.element if element is None else element
        where = f"<{self.element.tag} name={self.attrs.get('name')!r}>"
        if element is not None:
            where += f": <{element.tag}>"
        return ModelFileError(reason, path=self.path, element=where, line=target.sourceline)
