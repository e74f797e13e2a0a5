"""The joint-type abstraction every joint plugin implements, and the contract the pipeline uses.

A joint type is a :class:`torch.nn.Module` subclass of :class:`JointType`. One instance exists per
joint of a model and owns that joint's learnable geometry as torch parameters. Built-in types live
in ``plugins/`` and register through the same ``register_joint_types`` hook a third party uses.

What the pipeline asks of a joint is a method, never an attribute name; it does not look inside a
joint's parameters. A minimal plugin implements :meth:`~JointType.transform`,
:meth:`~JointType.to_spec`, :meth:`~JointType.to_mjcf` and :meth:`~JointType.to_urdf`; it
identifies and exports, and the base class's defaults make the rest a no-op. What a type
implements beyond that is used by every stage:

- :meth:`~JointType.lines` — its lines as :class:`JointLine` (axis and point, in the frame the
  joint acts in): ``kinid simulate --perturb-deg`` tilts and moves them, the functional start
  puts a hinge on the data's axis, the gauge stage fixes their sense and (for a line whose
  point may slide, :attr:`JointLine.slides`) their point, ``report.json`` and ``kinid
  evaluate`` give every one of them in the measured frames;
- :meth:`~JointType.set_line` and :meth:`~JointType.flip_sense` — the edits those stages make;
- :meth:`~JointType.conjugate` — a rigid move of the whole joint, so the gauge stage can turn
  the content of a body above it;
- :meth:`~JointType.dof_kinds` and :meth:`~JointType.dof_limits` — per-DOF units and limits
  (:meth:`kinid.KinematicModel.joint_ranges`, simulated motion);
- :meth:`~JointType.read_spec` — what it reads from its element in a URDF or MJCF file
  (:class:`kinid.model.joint_element.JointElement`: attributes and child elements).
"""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np
import torch
from torch import Tensor

from kinid.errors import ConfigError
from kinid.model.export_steps import MjcfJoint, UrdfStep
from kinid.model.joint_derivatives import LinearTermsDerivatives
from kinid.model.joint_element import JointElement
from kinid.model.joint_line import (
    POINT_ALONG_AXIS,
    POINT_FIXED,
    POINT_GAUGES,
    POINT_IN_PLANE,
    ROTATION,
    TRANSLATION,
    JointLine,
)
from kinid.model.spec import JointSpec

__all__ = [
    "JointType",
    "JointLine",
    "UrdfStep",
    "MjcfJoint",
    "AXES",
    "POSITIONS",
    "ROTATION",
    "TRANSLATION",
    "POINT_FIXED",
    "POINT_ALONG_AXIS",
    "POINT_IN_PLANE",
    "POINT_GAUGES",
    "axis_joint_mjcf",
    "hinge_line",
]

AXES = "axes"
"""Parameter group of joint axis directions."""
POSITIONS = "positions"
"""Parameter group of joint positions (points on axes, rotation centres)."""


def hinge_line(joint: JointType) -> JointLine | None:
    """The line of ``joint`` when it is a one-DOF joint turning about one line, else None.

    A hinge's motion is a rotation about that line (a screw's too, with a translation along it:
    see :attr:`JointLine.pitch`); the gauge stage fixes the angle offset of one with pitch 0.
    """
    if joint.ndof != 1 or joint.floating:
        return None
    lines = joint.lines()
    if len(lines) != 1:
        return None
    line = lines[0]
    if line.axis is None or line.kind != ROTATION or line.dof != 0:
        return None
    return line


class JointType(torch.nn.Module, abc.ABC):
    """Base class of joint types.

    Subclasses set the class attributes and implement :meth:`transform`, :meth:`to_spec`,
    :meth:`to_mjcf` and :meth:`to_urdf`. The transform takes the joint's own columns of q, in the
    units of the file (radians, metres), and equals the identity at ``q = ref`` (MuJoCo's qpos0),
    so the file's pose is the pose at ``qpos0``. The geometry methods (:meth:`lines`,
    :meth:`set_line`, :meth:`flip_sense`, :meth:`conjugate`, :meth:`dof_limits`) have defaults
    for a type without lines; see the module's docstring for who uses them.
    """

    type_name: ClassVar[str]
    """Name used in the registry and in messages (``revolute``)."""
    description: ClassVar[str] = ""
    """One line shown by ``kinid plugins``."""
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
    reads_element: ClassVar[bool] = False
    """True when the type overrides :meth:`read_spec` (set for every subclass, not by hand):
    the readers call it only then, so a type registered as a :class:`kinid.LazyClass` that
    declares ``reads_element=False`` is not imported to read a file."""

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        own = cls.read_spec.__func__  # type: ignore[attr-defined]
        cls.reads_element = own is not JointType.read_spec.__func__  # type: ignore[attr-defined]

    def __init__(self, spec: JointSpec) -> None:
        super().__init__()
        self.name = spec.name
        self.ref = float(spec.ref)
        self.range = spec.range
        self.attrs = dict(spec.attrs)

    @classmethod
    def read_spec(cls, spec: JointSpec, element: JointElement) -> JointSpec:
        """Complete a reader's :class:`JointSpec` from the joint's element in the file.

        Readers fill the fields common to all joints (name, axis, pos, ref, range; URDF
        ``<limit>`` only for ``revolute``/``prismatic``); a type that needs more (a screw pitch,
        a second axis, its own limits) reads it here from the element's attributes or children.

        Args:
            spec: The spec the reader built.
            element: The joint's element: attributes (MJCF after defaults), child elements, the
                file, the frame of its coordinates and its angle unit.

        Returns:
            The completed spec (may be ``spec`` itself).

        Raises:
            ModelFileError: A bad value (use ``element.error(...)``, which names the file and
                line).
        """
        return spec

    def dof_names(self) -> list[str]:
        """Names of this joint's columns of q."""
        if self.floating:
            return []
        return [self.name + suffix for suffix in self.dof_suffixes]

    def dof_kinds(self) -> tuple[str, ...]:
        """Per DOF, :data:`ROTATION` (q is an angle) or :data:`TRANSLATION` (a length).

        The default follows :attr:`angular`; a joint mixing both overrides it.
        """
        return ((ROTATION if self.angular else TRANSLATION),) * self.ndof

    def dof_limits(self) -> list[tuple[float, float] | None]:
        """Per DOF, its ``(lower, upper)`` limits in q's units, or None when unlimited.

        The default gives a one-DOF joint its :attr:`range` and leaves the DOF of other joints
        unlimited; a multi-DOF type with limits overrides it. The list has :attr:`ndof` entries.
        """
        if self.ndof == 1:
            return [None if self.range is None else (float(self.range[0]), float(self.range[1]))]
        return [None] * self.ndof

    # --- lines -------------------------------------------------------------------------------

    def lines(self) -> list[JointLine]:
        """The joint's lines (see :class:`JointLine`); the default, ``[]``, means none.

        A joint without lines is identified and exported like any other; the stages that edit
        lines (perturbation, functional start, gauges) leave it alone and the report gives only
        its frame's origin.
        """
        return []

    def set_line(self, k: int, axis: np.ndarray | None, point: np.ndarray) -> None:
        """Put line ``k`` at ``(axis, point)``, in place and without gradient tracking.

        ``axis`` need not be unit length (the joint normalises it where it needs to);
        ``axis=None`` is only valid for a line without an axis. Given the axis :meth:`lines`
        gave, only the point moves (the axis's parameters keep their values exactly). Lines may
        share parameters (intersecting axes share their centre): setting one may move another.

        Raises:
            ConfigError: ``k`` is not a line of this joint, or the axis does not fit it.
        """
        self._line(k)
        raise ConfigError(f"joint {self.name!r} ({self.type_name}) cannot move its line {k}")

    def flip_sense(self, k: int) -> tuple[float, float]:
        """Reverse line ``k``'s axis in place, keeping the motion; return the coordinate map.

        The line's DOF then reads ``q_new = scale · q_old + offset`` (a revolute joint:
        ``-1, 2·ref``), so ``T_new(q_new) = T_old(q_old)``; the joint's limits of that DOF
        follow. Whoever holds coordinates of the joint applies the same map: the gauge stage
        passes it to :meth:`kinid.Encoder.reparametrize`, so the encoder's output follows.

        Returns:
            ``(scale, offset)``.

        Raises:
            ConfigError: ``k`` is not a line of this joint, or it has no axis.
        """
        self._line(k)
        raise ConfigError(f"joint {self.name!r} ({self.type_name}) cannot flip its line {k}")

    def conjugate(self, motion: np.ndarray) -> bool:
        """Move the whole joint rigidly: afterwards ``T(q) = M · T_before(q) · M⁻¹`` for all q.

        Its lines move with ``M`` (axes rotated, points moved). The gauge stage uses it to turn
        the content of a body above the joint without changing the joint's coordinates.

        Args:
            motion: ``(4, 4)`` rigid transform ``M`` in the frame the joint acts in.

        Returns:
            True, or False (the default) when the joint cannot: then nothing changed.
        """
        return False

    def _line(self, k: int) -> JointLine:
        """Line ``k``, or a :class:`ConfigError` naming the lines there are."""
        lines = self.lines()
        if not 0 <= k < len(lines):
            raise ConfigError(
                f"joint {self.name!r} ({self.type_name}) has {len(lines)} line(s); "
                f"there is no line {k}"
            )
        return lines[k]

    # --- motion ------------------------------------------------------------------------------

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

    def linear_terms_derivatives(self, q: Tensor) -> LinearTermsDerivatives | None:
        """Optional: :meth:`linear_terms` with their derivatives in closed form.

        The default, None: forward-mode AD on the joint (:mod:`kinid.model.joint_derivatives`).
        """
        return None

    @abc.abstractmethod
    def to_spec(self) -> JointSpec:
        """The joint's current (learned) geometry as a spec."""

    @abc.abstractmethod
    def to_mjcf(self) -> list[MjcfJoint]:
        """MJCF ``<joint>`` elements reproducing this joint with the same coordinates.

        Each ``hinge``/``slide`` element takes one of the joint's columns of q, a ``ball`` three,
        in order (:mod:`kinid.model.export_steps`); every export is read back by kinid and its
        FK compared over all of them.

        Raises:
            ExportError: The joint cannot be expressed in MJCF.
        """

    @abc.abstractmethod
    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        """URDF joints reproducing this joint, and the fixed tail transform after the last one.

        Steps are of the kinds the writer writes (:data:`kinid.model.export_steps.URDF_KINDS`);
        the moving steps without ``mimic`` take the joint's columns of q one each, in order
        (:mod:`kinid.model.export_steps`); every export is read back by kinid and its FK
        compared over all of them.

        Raises:
            ExportError: The joint cannot be expressed in URDF.
        """

    def qpos0(self) -> Tensor:
        """Coordinates at which the joint is the identity, shape ``(ndof,)``."""
        value = self.ref if self.ndof == 1 else 0.0
        ref = torch.full((self.ndof,), value, dtype=torch.float64)
        return ref

    def groups(self) -> dict[str, list[torch.nn.Parameter]]:
        """This joint's parameters by group (as :attr:`parameter_groups` declares them).

        Raises:
            ConfigError: A declared name is not a parameter of the joint.
        """
        params = dict(self.named_parameters())
        out: dict[str, list[torch.nn.Parameter]] = {}
        for name, group in self.parameter_groups.items():
            if name not in params:
                raise ConfigError(
                    f"joint type {self.type_name!r} puts {name!r} in parameter group {group!r}, "
                    f"but it has no such parameter; parameters: {', '.join(params) or 'none'}"
                )
            out.setdefault(group, []).append(params[name])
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
    if spec.range is not None and spec.range[0] < spec.range[1]:
        attrs["limited"] = "true"
        attrs["range"] = fmt_vec(spec.range)
    # an empty range (URDF exporters write lower = upper = 0 for "not set") is written unlimited:
    # MuJoCo refuses range[0] >= range[1]
    return MjcfJoint(attrs)
