"""What a joint type's export hooks return: URDF steps and MJCF joints, of kinds a writer writes.

:meth:`kinid.JointType.to_urdf` returns :class:`UrdfStep` objects and
:meth:`kinid.JointType.to_mjcf` :class:`MjcfJoint` objects (both re-exported by
:mod:`kinid.model.joint_type`, where plugins import them). Each checks its kind when it is made:
a kind the writer cannot write fully (a URDF ``planar`` joint, whose second translation and
normal the writer has no place for; an MJCF ``universal`` joint, which MuJoCo does not have) is an
:class:`UnwritableKindError`, raised inside the hook, before any file is written. The writers
call the hooks through :func:`kinid.model.export_checks.urdf_steps` and
:func:`~kinid.model.export_checks.mjcf_joints`, which add the joint, its type and the plugin that
registered it to the message.

How the steps of a joint take its coordinates (what the writers and the export check rely on):
the URDF steps that move (``revolute``, ``continuous``, ``prismatic``) and follow no other joint
(no ``mimic``) take the joint's columns of q one each, in order, with the same value; an MJCF
``hinge`` or ``slide`` takes one column, a ``ball`` three (the rotation vector), in order; fixed
steps, ``floating`` / ``free`` ones (driven by measured poses) and mimic steps take none.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinid.errors import ExportError

__all__ = [
    "UrdfStep",
    "MjcfJoint",
    "URDF_KINDS",
    "MJCF_KINDS",
    "URDF_MOVING",
    "MJCF_COLUMNS",
    "UnwritableKindError",
]

URDF_KINDS = ("revolute", "continuous", "prismatic", "fixed", "floating")
"""URDF joint types the URDF writer writes fully (a ``planar`` joint's normal and second
translation it would lose)."""
URDF_MOVING = ("revolute", "continuous", "prismatic")
"""URDF joint types that take one coordinate (unless they mimic another joint)."""
MJCF_COLUMNS = {"hinge": 1, "slide": 1, "ball": 3, "free": 0}
"""MJCF joint types MuJoCo has, and how many of the joint's coordinates each takes."""
MJCF_KINDS = tuple(MJCF_COLUMNS)
"""MJCF ``<joint type>`` values the MJCF writer writes (a missing ``type`` is ``hinge``)."""


class UnwritableKindError(ExportError):
    """An export hook made a step (or element) of a kind the writer cannot write fully.

    Attributes:
        format: ``URDF`` or ``MJCF``.
        kind: The kind given.
        valid: The kinds the writer writes.
    """

    def __init__(self, format: str, kind: object, valid: tuple[str, ...]) -> None:
        self.format = format
        self.kind = kind
        self.valid = valid
        super().__init__(
            f"{format} joint type {kind!r} cannot be written; the {format} writer writes "
            + ", ".join(valid)
        )


def _check_kind(format: str, kind: object, valid: tuple[str, ...]) -> None:
    if not isinstance(kind, str) or kind not in valid:
        raise UnwritableKindError(format, kind, valid)


@dataclass(frozen=True)
class UrdfStep:
    """One URDF joint of the chain that expresses a kinid joint in URDF.

    A kinid joint ``J(q)`` is written as ``origin_1 · M_1(q) · origin_2 · M_2(q) ... · tail`` where
    each ``M_k`` is the motion of a plain URDF joint (revolute, prismatic, fixed) about ``axis``.

    Raises:
        UnwritableKindError: ``type`` is not one of :data:`URDF_KINDS`.
    """

    origin: np.ndarray
    """(4, 4) fixed transform before the motion (the URDF ``<origin>``)."""
    type: str
    """URDF joint type: ``revolute``, ``continuous``, ``prismatic``, ``fixed`` or ``floating``."""
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    """Motion axis in the frame after ``origin``."""
    limits: tuple[float, float] | None = None
    """Lower/upper limit in URDF coordinates, or None."""
    mimic: tuple[str, float, float] | None = None
    """``(leader joint, multiplier, offset)`` when this step follows another joint."""

    def __post_init__(self) -> None:
        _check_kind("URDF", self.type, URDF_KINDS)


@dataclass(frozen=True)
class MjcfJoint:
    """One MJCF ``<joint>`` element that expresses (part of) a kinid joint.

    Raises:
        UnwritableKindError: ``attrs["type"]`` is not one of :data:`MJCF_KINDS`.
    """

    attrs: dict[str, str]
    """Attributes to write, already formatted (``type``, ``name``, ``pos``, ``axis``...)."""

    def __post_init__(self) -> None:
        _check_kind("MJCF", self.attrs.get("type", "hinge"), MJCF_KINDS)
