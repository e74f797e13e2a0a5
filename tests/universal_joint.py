"""A third-party two-DOF joint type for the joint-contract tests: a universal (Cardan) joint.

``T(q) = Trans(c) · Rot(a1, q1) · Rot(a2, q2) · Trans(-c)``: two hinges whose axes intersect at
the centre ``c``; both axes and the centre are learnable. It implements the whole contract of
:class:`kinid.JointType` through its public API only, as an out-of-tree plugin would.

Files: URDF ``<joint type="universal">`` with ``<axis>`` and ``<limit>`` for the first hinge and
``<axis2 xyz>`` / ``<limit2 lower upper>`` for the second; MJCF ``<joint type="universal"
axis2="..." range2="...">`` (``range2`` in the file's angle unit). Exported as two hinges.
"""

from __future__ import annotations

import numpy as np
import torch

import kinid
from kinid.formatting import fmt_vec
from kinid.geometry import normalize, rodrigues, translation
from kinid.model.joint_element import URDF, JointElement
from kinid.model.joint_type import (
    AXES,
    POSITIONS,
    ROTATION,
    JointLine,
    JointType,
    MjcfJoint,
    UrdfStep,
)
from kinid.model.spec import JointSpec

RANGE2 = "universal:range2"
"""``JointSpec.attrs`` key of the second hinge's limits (``"lower upper"``, radians)."""


def _floats(element: JointElement, text: str, n: int, where) -> np.ndarray:
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (n,):
        raise element.error(f"{text!r} is not {n} numbers", where)
    return values


class UniversalJoint(JointType):
    """Two intersecting hinges with learnable axes and centre."""

    type_name = "universal"
    aliases = ("cardan",)
    mjcf_types = ("universal",)
    urdf_types = ("universal",)
    ndof = 2
    angular = True
    dof_suffixes = (".1", ".2")
    parameter_groups = {"first": AXES, "second": AXES, "centre": POSITIONS}

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        second = spec.params.get("axis2", np.cross(spec.axis, [0.3, -0.5, 0.8]))
        self.first = torch.nn.Parameter(torch.tensor(spec.axis / np.linalg.norm(spec.axis)))
        self.second = torch.nn.Parameter(torch.tensor(second / np.linalg.norm(second)))
        self.centre = torch.nn.Parameter(torch.tensor(spec.pos, dtype=torch.float64))
        second_range = None
        if RANGE2 in spec.attrs:
            low, high = (float(v) for v in spec.attrs[RANGE2].split())
            second_range = (low, high)
        self.ranges = [spec.range, second_range]

    @classmethod
    def read_spec(cls, spec: JointSpec, element: JointElement) -> JointSpec:
        if element.format == URDF:
            limits = [element.child("limit"), element.child("limit2")]
            for k, limit in enumerate(limits):
                if limit is None:
                    continue
                low, high = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
                if not low < high:
                    raise element.error(f"needs lower < upper; got {low} {high}", limit)
                if k == 0:
                    spec.range = (low, high)
                else:
                    spec.attrs[RANGE2] = f"{low!r} {high!r}"
            axis2 = element.child("axis2")
            if axis2 is not None:
                spec.params["axis2"] = _floats(element, axis2.get("xyz", ""), 3, axis2)
            return spec
        spec.attrs.pop("axis2", None)  # read here, not written back on the exported hinges
        spec.attrs.pop("range2", None)
        if "axis2" in element:
            axis2 = _floats(element, element["axis2"], 3, None)
            spec.params["axis2"] = element.frame[:3, :3] @ axis2
        if "range2" in element:
            low, high = (element.angle(v) for v in _floats(element, element["range2"], 2, None))
            spec.attrs[RANGE2] = f"{low!r} {high!r}"
        return spec

    def _axes(self) -> tuple[torch.Tensor, torch.Tensor]:
        return normalize(self.first), normalize(self.second)

    def transform(self, q):
        first, second = self._axes()
        rot = rodrigues(first, q[:, 0]) @ rodrigues(second, q[:, 1])  # (m, 3, 3)
        return rot, self.centre - rot @ self.centre

    def dof_limits(self):
        return [None if r is None else (float(r[0]), float(r[1])) for r in self.ranges]

    def lines(self):
        centre = self.centre.detach().double().numpy()
        return [
            JointLine(axis.detach().double().numpy(), centre, ROTATION, dof=k)
            for k, axis in enumerate(self._axes())
        ]

    def set_line(self, k, axis, point):
        self._line(k)
        if axis is None:
            raise kinid.ConfigError(f"joint {self.name!r} (universal): line {k} needs an axis")
        with torch.no_grad():
            raw = (self.first, self.second)[k]
            raw.copy_(torch.as_tensor(axis).to(raw))
            self.centre.copy_(torch.as_tensor(point).to(self.centre))

    def flip_sense(self, k):
        """``Rot(-a, -q) = Rot(a, q)``: q_k maps to ``-q_k``, its limits with it."""
        self._line(k)
        with torch.no_grad():
            (self.first, self.second)[k].neg_()
        if self.ranges[k] is not None:
            low, high = self.ranges[k]
            self.ranges[k] = (-high, -low)
            self.range = self.ranges[0]
        return -1.0, 0.0

    def conjugate(self, motion):
        rot, shift = motion[:3, :3], motion[:3, 3]
        for k, line in enumerate(self.lines()):
            self.set_line(k, rot @ line.axis, rot @ line.point + shift)
        return True

    def to_spec(self) -> JointSpec:
        first, second = (a.detach().double().numpy() for a in self._axes())
        attrs = dict(self.attrs)
        if self.ranges[1] is not None:
            attrs[RANGE2] = f"{self.ranges[1][0]!r} {self.ranges[1][1]!r}"
        return JointSpec(
            name=self.name,
            type=self.type_name,
            axis=first,
            pos=self.centre.detach().double().numpy(),
            range=self.ranges[0],
            params={"axis2": second},
            attrs=attrs,
        )

    def to_mjcf(self):
        out = []
        for k, line in enumerate(self.lines()):
            name = self.name if k == 0 else f"{self.name}__2"
            attrs = {"name": name, "type": "hinge", "pos": fmt_vec(line.point)}
            attrs["axis"] = fmt_vec(line.axis)
            if self.ranges[k] is not None:
                attrs.update(limited="true", range=fmt_vec(self.ranges[k]))
            out.append(MjcfJoint(attrs))
        return out

    def to_urdf(self):
        steps = []
        for k, line in enumerate(self.lines()):
            origin = translation(line.point) if k == 0 else np.eye(4)
            kind = "continuous" if self.ranges[k] is None else "revolute"
            steps.append(UrdfStep(origin, kind, line.axis, self.ranges[k]))
        return steps, translation(-self.lines()[0].point)


@kinid.hookimpl
def register_joint_types(register):
    """Register the universal joint type."""
    register(UniversalJoint)
