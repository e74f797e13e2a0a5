"""Prismatic joint (URDF ``prismatic``, MJCF ``slide``): ``T(q) = Trans(a · (q - ref))``.

The unit axis ``a`` is learnable. MJCF's slide ``pos`` does not move anything (it only places the
joint's anchor for drawing and constraints); it is kept and written back but not learned.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

import kinid
from kinid.errors import ConfigError
from kinid.geometry import normalize, translation
from kinid.model.joint_type import (
    AXES,
    TRANSLATION,
    JointLine,
    JointType,
    MjcfJoint,
    UrdfStep,
    axis_joint_mjcf,
)
from kinid.model.spec import JointSpec


class PrismaticJoint(JointType):
    """One translational DOF along a learnable axis."""

    type_name = "prismatic"
    description = "one translation along a learnable axis (URDF prismatic, MJCF slide)"
    aliases = ("slide",)
    mjcf_types = ("slide",)
    urdf_types = ("prismatic",)
    ndof = 1
    parameter_groups = {"axis_raw": AXES}

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        axis = spec.axis / np.linalg.norm(spec.axis)
        self.axis_raw = torch.nn.Parameter(torch.tensor(axis, dtype=torch.float64))  # (3,)
        self.register_buffer("anchor", torch.tensor(spec.pos, dtype=torch.float64))  # (3,)

    @property
    def axis(self) -> Tensor:
        """Unit axis direction, shape ``(3,)``."""
        return normalize(self.axis_raw)

    def lines(self) -> list[JointLine]:
        """The axis, through the anchor (which the motion does not depend on)."""
        axis = self.axis.detach().cpu().double().numpy()
        anchor = self.anchor.detach().cpu().double().numpy()
        return [JointLine(axis, anchor, TRANSLATION, dof=0)]

    def set_line(self, k: int, axis: np.ndarray | None, point: np.ndarray) -> None:
        self._line(k)
        if axis is None:
            raise ConfigError(f"joint {self.name!r} (prismatic): its line needs an axis")
        with torch.no_grad():
            if not np.array_equal(axis, self.lines()[0].axis):  # its own axis: kept as it is
                self.axis_raw.copy_(torch.as_tensor(axis).to(self.axis_raw))
            self.anchor.copy_(torch.as_tensor(point).to(self.anchor))

    def flip_sense(self, k: int) -> tuple[float, float]:
        """``(q - ref)·a = (2·ref - q - ref)·(-a)``: q maps to ``2·ref - q``, the range with it."""
        self._line(k)
        with torch.no_grad():
            self.axis_raw.neg_()
        if self.range is not None:
            low, high = self.range
            self.range = (2.0 * self.ref - high, 2.0 * self.ref - low)
        return -1.0, 2.0 * self.ref

    def conjugate(self, motion: np.ndarray) -> bool:
        line = self.lines()[0]
        self.set_line(0, motion[:3, :3] @ line.axis, motion[:3, :3] @ line.point + motion[:3, 3])
        return True

    def linear_terms(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        axis = self.axis.unsqueeze(-1)  # (3, 1)
        eye = torch.eye(3, dtype=axis.dtype, device=axis.device)
        basis = torch.cat([eye * 0, axis], 1).unsqueeze(0)  # (1, 3, 4): t = (q - ref) a
        base = torch.cat([eye, axis * 0], 1)  # (3, 4): R = I
        return q[:, :1] - self.ref, basis, base

    def transform(self, q: Tensor) -> tuple[Tensor, Tensor]:
        m = q.shape[0]
        rot = torch.eye(3, dtype=q.dtype, device=q.device).expand(m, 3, 3)
        trans = (q[:, :1] - self.ref) * self.axis  # (m, 3)
        return rot, trans

    def to_spec(self) -> JointSpec:
        return JointSpec(
            name=self.name,
            type=self.type_name,
            axis=self.axis.detach().cpu().double().numpy(),
            pos=self.anchor.detach().cpu().double().numpy(),
            ref=self.ref,
            range=self.range,
            attrs=self.attrs,
        )

    def to_mjcf(self) -> list[MjcfJoint]:
        return [axis_joint_mjcf(self.to_spec(), "slide")]

    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        spec = self.to_spec()
        limits = self.range if self.range is not None else (-1e3, 1e3)
        step = UrdfStep(
            origin=translation(-self.ref * spec.axis),
            type="prismatic",
            axis=spec.axis,
            limits=limits,
        )
        return [step], np.eye(4)


@kinid.hookimpl
def register_joint_types(register):
    """Register the prismatic joint type."""
    register(PrismaticJoint)
