"""Frame names qualified by their kind: ``body:NAME``, ``link:NAME``, ``site:NAME``...

MuJoCo keeps bodies and sites in separate namespaces, kinid's frames share one. A site whose
name a body also has is the frame ``site:NAME`` (:mod:`kinid.model.formats.mjcf_names`); the bare
name is the body. Wherever a frame is named (the API, ``--map``, recordings), a name may be
qualified by its kind to say which one is meant.
"""

from __future__ import annotations

from collections.abc import Callable, Container

__all__ = ["KINDS", "resolve_frame_name"]

KINDS = ("body", "link", "site", "tracker")
"""The kinds a frame name may be qualified with."""


def resolve_frame_name(
    name: str, frames: Container[str], kind_of: Callable[[str], str]
) -> str | None:
    """The frame ``name`` addresses among ``frames`` (names), or None when none.

    Args:
        name: A frame's name, or ``KIND:NAME``.
        frames: The model's frame names.
        kind_of: A frame name's kind (``body``, ``link``, ``site``, ``tracker``).
    """
    if name in frames:
        return name
    kind, sep, bare = name.partition(":")
    if sep and kind in KINDS and bare in frames and kind_of(bare) == kind:
        return bare
    return None
