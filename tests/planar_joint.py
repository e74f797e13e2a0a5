"""A third-party three-DOF joint type for the multi-DOF tests: URDF's planar joint.

``T(x, y, θ) = Trans(x·u + y·v) · Trans(c) · Rot(n, θ) · Trans(-c)``: two slides in the plane normal
to ``n`` (``u`` and ``v = n × u``) and a rotation about ``n`` through the point ``c``. Moving ``c``
within the plane changes the motion only by a translation in the plane, which the two slides take
up, so the rotation's point is a gauge in the plane (``JointLine.point_gauge = "plane"``); and the
slides' directions may turn together in the plane, mixing ``x`` and ``y``
(``JointLine.direction_gauge``): the data determine the plane, not the directions in it. URDF:
``<joint type="planar">`` with ``<axis>`` the normal; unlimited. Exported to URDF as two prismatic
joints and a continuous one, to MJCF as two slides and a hinge.
"""

from __future__ import annotations

import numpy as np
import torch

import kinid
from kinid.formatting import fmt_vec
from kinid.geometry import normalize, rodrigues, translation
from kinid.model.joint_type import (
    AXES,
    POINT_IN_PLANE,
    POSITIONS,
    ROTATION,
    TRANSLATION,
    JointLine,
    JointType,
    MjcfJoint,
    UrdfStep,
)
from kinid.model.spec import JointSpec


def _in_plane(normal: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``normal`` (the first slide's direction)."""
    trial = np.eye(3)[int(np.argmin(np.abs(normal)))]
    first = np.cross(normal, trial)
    return first / np.linalg.norm(first)


class PlanarJoint(JointType):
    """Two slides in a plane and a rotation about its normal."""

    type_name = "planar"
    urdf_types = ("planar",)
    mjcf_types = ()
    ndof = 3
    dof_suffixes = (".x", ".y", ".theta")
    parameter_groups = {"normal": AXES, "first": AXES, "centre": POSITIONS}

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        normal = np.asarray(spec.axis, dtype=np.float64)
        normal = normal / np.linalg.norm(normal)
        first = spec.params.get("first", _in_plane(normal))
        self.normal = torch.nn.Parameter(torch.tensor(normal))
        self.first = torch.nn.Parameter(torch.tensor(np.asarray(first, dtype=np.float64)))
        self.centre = torch.nn.Parameter(torch.tensor(spec.pos, dtype=torch.float64))
        self.register_buffer("handed", torch.tensor(float(spec.params.get("handed", 1.0))))

    def _frame(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(u, v, n)``: the slides' directions and the normal, ``v = ±n × u``."""
        normal = normalize(self.normal)
        first = normalize(self.first - (self.first @ normal) * normal)
        return first, self.handed.to(first) * torch.linalg.cross(normal, first), normal

    def set_line(self, k, axis, point):
        """Line 0 or 1: a slide's direction (in the plane); line 2: the normal and the point."""
        self._line(k)
        axis = torch.as_tensor(np.asarray(axis, dtype=np.float64))
        with torch.no_grad():
            if k == 2:
                self.normal.copy_(axis)
                self.centre.copy_(torch.as_tensor(np.asarray(point, dtype=np.float64)))
            elif k == 0:
                self.first.copy_(axis)
            else:  # v = ±n × u: u = ±v × n
                self.first.copy_(self.handed * torch.linalg.cross(axis, normalize(self.normal)))

    def flip_sense(self, k):
        """Reverse one direction, keeping the others: its coordinate maps to its negative."""
        self._line(k)
        with torch.no_grad():
            if k == 0:
                self.first.neg_()
            elif k == 2:
                self.normal.neg_()
            self.handed.neg_()  # keeps v in cases 0 and 2, reverses it in case 1
        return -1.0, 0.0

    def conjugate(self, motion):
        rot = torch.as_tensor(np.asarray(motion[:3, :3], dtype=np.float64))
        shift = torch.as_tensor(np.asarray(motion[:3, 3], dtype=np.float64))
        with torch.no_grad():
            self.normal.copy_(rot @ self.normal)
            self.first.copy_(rot @ self.first)
            self.centre.copy_(rot @ self.centre + shift)
        return True

    def dof_kinds(self):
        return (TRANSLATION, TRANSLATION, ROTATION)

    def dof_limits(self):
        return [None, None, None]

    def transform(self, q):
        u, v, n = self._frame()
        rot = rodrigues(n, q[:, 2])
        shift = q[:, 0:1] * u + q[:, 1:2] * v
        return rot, shift + self.centre - rot @ self.centre

    def lines(self):
        u, v, n = (a.detach().double().numpy() for a in self._frame())
        c = self.centre.detach().double().numpy()
        return [
            JointLine(u, c, TRANSLATION, dof=0, direction_gauge=True),
            JointLine(v, c, TRANSLATION, dof=1, direction_gauge=True),
            JointLine(n, c, ROTATION, dof=2, point_gauge=POINT_IN_PLANE),
        ]

    def to_spec(self) -> JointSpec:
        u, _, n = (a.detach().double().numpy() for a in self._frame())
        return JointSpec(
            name=self.name,
            type=self.type_name,
            axis=n,
            pos=self.centre.detach().double().numpy(),
            params={"first": u, "handed": float(self.handed)},
            attrs=dict(self.attrs),
        )

    def to_mjcf(self):
        u, v, n = (a.detach().double().numpy() for a in self._frame())
        c = fmt_vec(self.centre.detach().double().numpy())
        return [
            MjcfJoint({"name": f"{self.name}__x", "type": "slide", "pos": c, "axis": fmt_vec(u)}),
            MjcfJoint({"name": f"{self.name}__y", "type": "slide", "pos": c, "axis": fmt_vec(v)}),
            MjcfJoint({"name": self.name, "type": "hinge", "pos": c, "axis": fmt_vec(n)}),
        ]

    def to_urdf(self):
        u, v, n = (a.detach().double().numpy() for a in self._frame())
        c = self.centre.detach().double().numpy()
        steps = [
            UrdfStep(np.eye(4), "prismatic", u, (-1e3, 1e3)),
            UrdfStep(np.eye(4), "prismatic", v, (-1e3, 1e3)),
            UrdfStep(translation(c), "continuous", n),
        ]
        return steps, translation(-c)


@kinid.hookimpl
def register_joint_types(register):
    """Register the planar joint type."""
    register(PlanarJoint)
