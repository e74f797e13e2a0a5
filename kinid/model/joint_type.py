"""The joint-type abstraction every joint plugin implements.

A joint type is a :class:`torch.nn.Module` subclass of :class:`JointType`. One instance exists per
joint of a model and owns that joint's learnable geometry as torch parameters. Built-in types live
in ``plugins/`` and register through the same ``register_joint_types`` hook a third party uses.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import torch
from torch import Tensor

from kinid.model.spec import JointSpec

__all__ = ["JointType", "UrdfStep", "MjcfJoint", "AXES", "POSITIONS", "axis_joint_mjcf"]

AXES = "axes"
"""Parameter group of joint axis directions."""
POSITIONS = "positions"
"""Parameter group of joint positions (points on axes, rotation centres)."""


@dataclass(frozen=True)
class UrdfStep:
    """One URDF joint of the chain that expresses a kinid joint in URDF.

    A kinid joint ``J(q)`` is written as ``origin_1 · M_1(q) · origin_2 · M_2(q) ... · tail`` where
    each ``M_k`` is the motion of a plain URDF joint (revolute, prismatic, fixed) about ``axis``.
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


@dataclass(frozen=True)
class MjcfJoint:
    """One MJCF ``<joint>`` element that expresses (part of) a kinid joint."""

    attrs: dict[str, str]
    """Attributes to write, already formatted (``type``, ``name``, ``pos``, ``axis``...)."""


class JointType(torch.nn.Module, abc.ABC):
    """Base class of joint types.

    Subclasses set the class attributes and implement :meth:`transform`, :meth:`to_spec`,
    :meth:`to_mjcf` and :meth:`to_urdf`. The transform takes the joint's own columns of q, in the
    units of the file (radians, metres), and equals the identity at ``q = ref`` (MuJoCo's qpos0),
    so the file's pose is the pose at ``qpos0``.
    """

    type_name: ClassVar[str]
    """Name used in the registry and in messages (``revolute``)."""
    aliases: ClassVar[tuple[str, ...]] = ()
    """Other names the registry accepts for this type."""
    mjcf_types: ClassVar[tuple[str, ...]] = ()
    """Values of MJCF ``<joint type=...>`` read as this type."""
    urdf_types: ClassVar[tuple[str, ...]] = ()
    """Values of URDF ``<joint type=...>`` read as this type."""
    ndof: ClassVar[int]
    """Number of columns of q this joint owns."""
    dof_suffixes: ClassVar[tuple[str, ...]] = ("",)
    """Suffix per DOF appended to the joint name to name q's columns (``""`` for 1-DOF joints)."""
    parameter_groups: ClassVar[dict[str, str]] = {}
    """Maps each parameter attribute name to its group (``axes``, ``positions``, or a new one)."""
    angular: ClassVar[bool] = False
    """True when q (and ``ref``/``range``) is an angle: readers convert it from degrees where the
    file says so (MJCF ``<compiler angle="degree">``)."""
    floating: ClassVar[bool] = False
    """True for a floating-base joint: it owns no columns of q; a measured pose drives it."""

    def __init__(self, spec: JointSpec) -> None:
        super().__init__()
        self.name = spec.name
        self.ref = float(spec.ref)
        self.range = spec.range
        self.attrs = dict(spec.attrs)

    @classmethod
    def read_spec(cls, spec: JointSpec, attrs: dict[str, str]) -> JointSpec:
        """Complete a reader's :class:`JointSpec` from the raw attributes of the element.

        Readers fill the fields common to all joints (name, axis, pos, ref, range); a type that
        needs more (a screw pitch, a coupling polynomial) reads it from ``attrs`` here.

        Args:
            spec: The spec the reader built.
            attrs: The element's attributes as strings (MJCF after defaults were applied).

        Returns:
            The completed spec (may be ``spec`` itself).
        """
        return spec

    def dof_names(self) -> list[str]:
        """Names of this joint's columns of q."""
        if self.floating:
            return []
        return [self.name + suffix for suffix in self.dof_suffixes]

    @abc.abstractmethod
    def transform(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Motion of the joint.

        Args:
            q: ``(m, ndof)`` joint coordinates.

        Returns:
            ``(R, t)`` of shapes ``(m, 3, 3)`` and ``(m, 3)``: the transform from the frame the
            joint acts in to the frame after the joint.
        """

    def linear_terms(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor] | None:
        """Optional fast path: the motion as ``[R | t] = base + Σ_k coeffs[:, k] · basis[k]``.

        Joints whose motion is linear in a few per-frame coefficients (revolute: ``sin θ`` and
        ``1 - cos θ``; prismatic: ``q - ref``) return ``(coeffs (m, k), basis (k, 3, 4),
        base (3, 4))`` so the kernel can fold the fixed transform before the joint into ``basis``.
        The default, None, means "use :meth:`transform`".
        """
        return None

    @abc.abstractmethod
    def to_spec(self) -> JointSpec:
        """The joint's current (learned) geometry as a spec."""

    @abc.abstractmethod
    def to_mjcf(self) -> list[MjcfJoint]:
        """MJCF ``<joint>`` elements reproducing this joint with the same coordinates.

        Raises:
            ExportError: The joint cannot be expressed in MJCF.
        """

    @abc.abstractmethod
    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        """URDF joints reproducing this joint, and the fixed tail transform after the last one.

        Raises:
            ExportError: The joint cannot be expressed in URDF.
        """

    def qpos0(self) -> Tensor:
        """Coordinates at which the joint is the identity, shape ``(ndof,)``."""
        value = self.ref if self.ndof == 1 else 0.0
        ref = torch.full((self.ndof,), value, dtype=torch.float64)
        return ref

    def groups(self) -> dict[str, list[torch.nn.Parameter]]:
        """This joint's parameters by group."""
        out: dict[str, list[torch.nn.Parameter]] = {}
        for attr, group in self.parameter_groups.items():
            out.setdefault(group, []).append(getattr(self, attr))
        return out

    def extra_repr(self) -> str:
        """The joint's name, shown in the module's repr."""
        return f"name={self.name!r}"


def axis_joint_mjcf(spec: JointSpec, mjcf_type: str) -> MjcfJoint:
    """The MJCF ``<joint>`` of a one-DOF joint along an axis (hinge, slide), full precision.

    Args:
        spec: The joint's current geometry (:meth:`JointType.to_spec`).
        mjcf_type: MJCF joint type to write.
    """
    from kinid.formatting import fmt_float, fmt_vec

    attrs = {
        "name": spec.name,
        "type": mjcf_type,
        "pos": fmt_vec(spec.pos),
        "axis": fmt_vec(spec.axis),
    }
    if spec.ref != 0.0:
        attrs["ref"] = fmt_float(spec.ref)
    if spec.range is not None:
        attrs["limited"] = "true"
        attrs["range"] = fmt_vec(spec.range)
    return MjcfJoint(attrs)
