"""Revolute joint (URDF ``revolute``/``continuous``, MJCF ``hinge``).

``T(q) = Trans(p) · Rot(a, q - ref) · Trans(-p)``: a rotation about the line through the point ``p``
with unit direction ``a``, both learnable and expressed in the frame the joint acts in.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from kinid.geometry import (
    homogeneous,
    np_axis_angle_quat,
    np_quat_to_matrix,
    skew,
    translation,
)
from kinid.model.axis_joint import AxisJoint
from kinid.model.joint_derivatives import LinearTermsDerivatives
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

    def linear_terms_derivatives(self, q: Tensor) -> LinearTermsDerivatives:
        # d/da_i of K is skew(e_i) = G_i, of K² is G_i K + K G_i; by the raw axis through
        # da/du = (I - a aᵀ) / |u|. By the point, only the translation column moves: -K e_j.
        coeffs, basis, base = self.linear_terms(q)
        angle = q[:, 0] - self.ref
        by_q = torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1).unsqueeze(-1)
        axis, point = self.axis, self.point.unsqueeze(-1)
        eye = torch.eye(3, dtype=axis.dtype, device=axis.device)
        k, gens = skew(axis), skew(eye)  # (3, 3), (3, 3, 3)
        by_axis = torch.stack(
            [torch.cat([g, -(g @ point)], -1) for g in (gens, gens @ k + k @ gens)], dim=1
        )  # (3, 2, 3, 4) by a_i
        d_axis = (eye - axis.unsqueeze(-1) * axis) / torch.linalg.vector_norm(self.axis_raw)
        by_raw = torch.einsum("ij,ikab->jkab", d_axis, by_axis)
        by_point = torch.zeros(3, 2, 3, 4, dtype=axis.dtype, device=axis.device)
        by_point[:, 0, :, 3] = -k.T
        by_point[:, 1, :, 3] = -(k @ k).T
        no_base = torch.zeros(3, 3, 4, dtype=axis.dtype, device=axis.device)
        return LinearTermsDerivatives(
            coeffs, basis, base, by_q, {"axis_raw": (by_raw, no_base), "point": (by_point, no_base)}
        )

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
