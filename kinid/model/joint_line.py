"""A line a joint turns about or slides along (:class:`JointLine`), and the kinds of DOF.

Joint types return their lines from :meth:`kinid.JointType.lines`; every stage that reads or
edits joint geometry (the functional start, ``simulate --perturb-deg``, the gauge stage, the
report, ``kinid evaluate``) goes through them. Re-exported by :mod:`kinid.model.joint_type`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "JointLine",
    "ROTATION",
    "TRANSLATION",
    "POINT_FIXED",
    "POINT_ALONG_AXIS",
    "POINT_IN_PLANE",
    "POINT_GAUGES",
]

ROTATION = "rotation"
"""A DOF (or line) that turns: q is an angle (radians), the line is the axis it turns about."""
TRANSLATION = "translation"
"""A DOF (or line) that slides: q is a length (metres), the line's axis is its direction."""
POINT_FIXED = "fixed"
""":attr:`JointLine.point_gauge`: the motion fixes the line's point."""
POINT_ALONG_AXIS = "line"
""":attr:`JointLine.point_gauge`: the point may slide along the axis (a hinge's)."""
POINT_IN_PLANE = "plane"
""":attr:`JointLine.point_gauge`: the point may move anywhere, the joint's other coordinates
taking up the change (a planar joint's rotation point)."""
POINT_GAUGES = (POINT_FIXED, POINT_ALONG_AXIS, POINT_IN_PLANE)
"""The values of :attr:`JointLine.point_gauge`."""


@dataclass(frozen=True, eq=False)
class JointLine:
    """A line a joint turns about or slides along, in the frame the joint acts in.

    The frame the joint acts in is its body's frame after the fixed transform and the joints
    listed before it (where ``JointSpec.axis``/``pos`` are expressed), with the joint itself at
    its identity (:meth:`kinid.JointType.qpos0`). A multi-DOF joint lists one line per DOF that
    moves about or along a line, in the order its motions apply (the first acts nearest the
    parent); a centre without an axis (a ball's) is a line with ``axis=None``.
    """

    axis: np.ndarray | None
    """``(3,)`` unit direction, or None for a centre without an axis (a ball joint)."""
    point: np.ndarray
    """``(3,)`` a point of the line (a rotation centre when ``axis`` is None). For a
    translation the motion does not depend on it; it only places the line."""
    kind: str = ROTATION
    """:data:`ROTATION` (turns about the line) or :data:`TRANSLATION` (slides along it)."""
    dof: int | None = None
    """Which of the joint's DOF (``0 .. ndof-1``) moves about / along the line; None when none
    does alone (a ball's centre)."""
    pitch: float = 0.0
    """Metres along the axis per radian about it (a screw joint); 0 for a plain rotation."""
    slides: bool = False
    """True when the point may move along the axis without changing the motion (a hinge's
    line): the gauge stage then puts it at the line's point closest to the origin of the frame.
    False when the motion fixes it (intersecting axes: their centre; a ball's centre)."""
    point_gauge: str | None = None
    """How much of the point the motion leaves free, one of :data:`POINT_GAUGES`:
    ``"fixed"`` (the motion fixes it), ``"line"`` (it may move along the axis: :attr:`slides`),
    ``"plane"`` (it may move anywhere: moving it perpendicular to the axis changes the motion
    only by what the joint's other coordinates take up, as a planar joint's rotation point
    trades with its two slides). None (the default) follows :attr:`slides`. ``"plane"`` implies
    :attr:`slides`; reports give such a point as None (a gauge, not a quantity of the data),
    with no standard error, and ``kinid evaluate`` compares only its axis."""

    direction_gauge: bool = False
    """True when the direction may turn within the span of the joint's other lines of the same
    kind without changing the motions the joint can make, its coordinates mixing: the two slides
    of a planar joint, whose plane the data determine but not their directions in it. Reports
    give the direction without a standard error, the verdict leaves it out, and ``kinid
    evaluate`` does not compare the line (nor, for a translation, its point, which reports then
    give as None)."""

    def __post_init__(self) -> None:
        if self.direction_gauge and self.axis is None:
            raise ValueError("JointLine direction_gauge needs an axis (a centre has none)")
        gauge = self.point_gauge
        if gauge is None:
            gauge = POINT_ALONG_AXIS if self.slides else POINT_FIXED
        if gauge not in POINT_GAUGES:
            raise ValueError(
                f"JointLine point_gauge {gauge!r} is not one of: {', '.join(POINT_GAUGES)}"
            )
        if gauge != POINT_FIXED and self.axis is None:
            raise ValueError(f"JointLine point_gauge {gauge!r} needs an axis (a centre has none)")
        object.__setattr__(self, "point_gauge", gauge)
        object.__setattr__(self, "slides", gauge != POINT_FIXED)
        # own float64 copies: a view of a parameter's memory would change with the parameter
        if self.axis is not None:
            object.__setattr__(self, "axis", np.array(self.axis, dtype=np.float64).reshape(3))
        object.__setattr__(self, "point", np.array(self.point, dtype=np.float64).reshape(3))
