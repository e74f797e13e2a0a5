"""Queries on a model's tree given a set of tracked bodies."""

from __future__ import annotations

from collections.abc import Container
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from kinid.model.kinematic_model import KinematicModel

__all__ = ["tracked_above", "tracked_below"]


def tracked_below(model: KinematicModel, body: str, tracked: Container[str]) -> list[str]:
    """Tracked bodies in ``body``'s subtree with no tracked body between them and ``body``."""
    if body in tracked:
        return [body]
    children: dict[str, list[str]] = {}
    for name in model.frame_names:
        parent = model.parent(name)
        if parent is not None:
            children.setdefault(parent, []).append(name)
    found, stack = [], list(children.get(body, []))
    while stack:
        name = stack.pop()
        if name in tracked:
            found.append(name)
        else:
            stack.extend(children.get(name, []))
    return found


def tracked_above(model: KinematicModel, body: str, tracked: Container[str]) -> str | None:
    """The nearest tracked body strictly above ``body``, or None."""
    parent = model.parent(body)
    while parent is not None:
        if parent in tracked:
            return parent
        parent = model.parent(parent)
    return None
