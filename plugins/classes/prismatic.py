"""Prismatic joint (URDF ``prismatic``, MJCF ``slide``): ``T(q) = Trans(a · (q - ref))``.

The unit axis ``a`` is learnable. MJCF's slide ``pos`` does not move anything (it only places the
joint's anchor for drawing and constraints); it is kept and written back but not learned.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from kinid.geometry import translation
from kinid.model.axis_joint import AxisJoint
from kinid.model.joint_derivatives import LinearTermsDerivatives
from kinid.model.joint_type import (
    AXES,
    TRANSLATION,
    MjcfJoint,
    UrdfStep,
    axis_joint_mjcf,
)
from kinid.model.spec import JointSpec


class PrismaticJoint(AxisJoint):
    """One translational DOF along a learnable axis."""

    type_name = "prismatic"
    description = "one translation along a learnable axis (URDF prismatic, MJCF slide)"
    aliases = ("slide",)
    mjcf_types = ("slide",)
    urdf_types = ("prismatic",)
    line_kind = TRANSLATION
    parameter_groups = {"axis_raw": AXES}

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        self.register_buffer("anchor", torch.tensor(spec.pos, dtype=torch.float64))  # (3,)

    def line_point(self) -> Tensor:
        return self.anchor

    def linear_terms(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        axis = self.axis.unsqueeze(-1)  # (3, 1)
        eye = torch.eye(3, dtype=axis.dtype, device=axis.device)
        basis = torch.cat([eye * 0, axis], 1).unsqueeze(0)  # (1, 3, 4): t = (q - ref) a
        base = torch.cat([eye, axis * 0], 1)  # (3, 4): R = I
        return q[:, :1] - self.ref, basis, base

    def linear_terms_derivatives(self, q: Tensor) -> LinearTermsDerivatives:
        # basis [0 | a]: by the raw axis through da/du = (I - a aᵀ) / |u|
        coeffs, basis, base = self.linear_terms(q)
        axis = self.axis
        eye = torch.eye(3, dtype=axis.dtype, device=axis.device)
        by_raw = torch.zeros(3, 1, 3, 4, dtype=axis.dtype, device=axis.device)
        by_raw[:, 0, :, 3] = ((eye - axis.unsqueeze(-1) * axis) / self.axis_raw.norm()).T
        by_q = torch.ones_like(coeffs).unsqueeze(-1)
        no_base = torch.zeros(3, 3, 4, dtype=axis.dtype, device=axis.device)
        return LinearTermsDerivatives(coeffs, basis, base, by_q, {"axis_raw": (by_raw, no_base)})

    def transform(self, q: Tensor) -> tuple[Tensor, Tensor]:
        m = q.shape[0]
        rot = torch.eye(3, dtype=q.dtype, device=q.device).expand(m, 3, 3)
        trans = (q[:, :1] - self.ref) * self.axis  # (m, 3)
        return rot, trans

    def to_mjcf(self) -> list[MjcfJoint]:
        return [axis_joint_mjcf(self.to_spec(), "slide")]

    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        spec = self.to_spec()
        # unlimited: a <limit> with effort and velocity only, which yourdfpy reads as unlimited
        step = UrdfStep(
            origin=translation(-self.ref * spec.axis),
            type="prismatic",
            axis=spec.axis,
            limits=self.range,
        )
        return [step], np.eye(4)
