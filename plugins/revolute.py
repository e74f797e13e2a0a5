"""Revolute joint (URDF ``revolute``/``continuous``, MJCF ``hinge``).

``T(q) = Trans(p) · Rot(a, q - ref) · Trans(-p)``: a rotation about the line through the point ``p``
with unit direction ``a``, both learnable and expressed in the frame the joint acts in.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

import kinid
from kinid.geometry import (
    homogeneous,
    np_axis_angle_quat,
    np_quat_to_matrix,
    skew,
    translation,
)
from kinid.model.axis_joint import AxisJoint
from kinid.model.joint_type import (
    AXES,
    POSITIONS,
    ROTATION,
    MjcfJoint,
    UrdfStep,
    axis_joint_mjcf,
)
from kinid.model.spec import JointSpec


class RevoluteJoint(AxisJoint):
    """One rotational DOF about a learnable axis line."""

    type_name = "revolute"
    description = "one rotation about a learnable axis line (URDF revolute/continuous, MJCF hinge)"
    aliases = ("hinge", "continuous")
    mjcf_types = ("hinge",)
    urdf_types = ("revolute", "continuous")
    line_kind = ROTATION
    line_slides = True
    angular = True
    parameter_groups = {"axis_raw": AXES, "point": POSITIONS}

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        self.point = torch.nn.Parameter(torch.tensor(spec.pos, dtype=torch.float64))  # (3,)

    def line_point(self) -> Tensor:
        return self.point

    def linear_terms(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        # R = I + sin θ K + (1 - cos θ) K² and t = p - R p = -sin θ K p - (1 - cos θ) K² p are
        # linear in (sin θ, 1 - cos θ).
        k = skew(self.axis)  # (3, 3)
        kk = k @ k
        point = self.point.unsqueeze(-1)  # (3, 1)
        basis = torch.stack([torch.cat([k, -(k @ point)], 1), torch.cat([kk, -(kk @ point)], 1)])
        base = torch.cat([torch.eye(3, dtype=point.dtype, device=point.device), point * 0], 1)
        angle = q[:, 0] - self.ref
        coeffs = torch.stack([torch.sin(angle), 1 - torch.cos(angle)], dim=-1)  # (m, 2)
        return coeffs, basis, base

    def transform(self, q: Tensor) -> tuple[Tensor, Tensor]:
        coeffs, basis, base = self.linear_terms(q)
        motion = torch.addmm(base.reshape(12), coeffs, basis.reshape(2, 12)).view(-1, 3, 4)
        return motion[..., :3], motion[..., 3]

    def to_mjcf(self) -> list[MjcfJoint]:
        return [axis_joint_mjcf(self.to_spec(), "hinge")]

    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        spec = self.to_spec()
        origin = homogeneous(np_quat_to_matrix(np_axis_angle_quat(spec.axis, -self.ref)), spec.pos)
        kind = "continuous" if self.range is None else "revolute"
        step = UrdfStep(origin=origin, type=kind, axis=spec.axis, limits=self.range)
        return [step], translation(-spec.pos)


@kinid.hookimpl
def register_joint_types(register):
    """Register the revolute joint type."""
    register(RevoluteJoint)
