"""Ball joint (MJCF ``ball``): three rotational DOF about a learnable centre ``p``.

Coordinates: the **rotation vector** ``r`` (axis times angle, radians) in the frame the joint acts
in, ``T(r) = Trans(p) · exp([r]×) · Trans(-p)``. It is smooth everywhere (no gimbal lock: the
exponential map is a local diffeomorphism for ``|r| < 2π``, and the gradient at the identity is
finite), and ``r = 0`` is MuJoCo's qpos0 (the identity quaternion). MuJoCo's qpos quaternion of a
ball joint is ``(cos(|r|/2), sin(|r|/2) r/|r|)``. q's columns are named ``<joint>.rx/.ry/.rz``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from kinid.errors import ConfigError, ExportError
from kinid.formatting import fmt_vec
from kinid.geometry import so3_exp
from kinid.model.joint_type import POSITIONS, ROTATION, JointLine, JointType, MjcfJoint, UrdfStep
from kinid.model.spec import JointSpec


class BallJoint(JointType):
    """Spherical joint parametrised by a rotation vector."""

    type_name = "ball"
    description = "spherical joint: any rotation about a learnable centre (MJCF ball)"
    aliases = ("spherical",)
    mjcf_types = ("ball",)
    ndof = 3
    angular = True
    dof_suffixes = (".rx", ".ry", ".rz")
    parameter_groups = {"point": POSITIONS}

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        self.point = torch.nn.Parameter(torch.tensor(spec.pos, dtype=torch.float64))  # (3,)
        self._axis = spec.axis

    def dof_limits(self) -> list[tuple[float, float] | None]:
        """Each component of ``r`` lies in ``±range[1]`` (MJCF limits the angle ``|r|``)."""
        if self.range is None:
            return [None] * 3
        bound = float(self.range[1])
        return [(-bound, bound)] * 3

    def lines(self) -> list[JointLine]:
        """The centre, without an axis (no DOF turns about a line of its own)."""
        return [JointLine(None, self.point.detach().cpu().double().numpy(), ROTATION)]

    def set_line(self, k: int, axis: np.ndarray | None, point: np.ndarray) -> None:
        self._line(k)
        if axis is not None:
            raise ConfigError(f"joint {self.name!r} (ball): its centre has no axis to set")
        with torch.no_grad():
            self.point.copy_(torch.as_tensor(point).to(self.point))

    def flip_sense(self, k: int) -> tuple[float, float]:
        self._line(k)
        raise ConfigError(f"joint {self.name!r} (ball): its centre has no axis to flip")

    def transform(self, q: Tensor) -> tuple[Tensor, Tensor]:
        rot = so3_exp(q)  # (m, 3, 3)
        trans = self.point - rot @ self.point  # (m, 3)
        return rot, trans

    def to_spec(self) -> JointSpec:
        return JointSpec(
            name=self.name,
            type=self.type_name,
            axis=self._axis,
            pos=self.point.detach().cpu().double().numpy(),
            range=self.range,
            attrs=self.attrs,
        )

    def to_mjcf(self) -> list[MjcfJoint]:
        attrs = {"name": self.name, "type": "ball", "pos": fmt_vec(self.to_spec().pos)}
        if self.range is not None:
            attrs["limited"] = "true"
            attrs["range"] = fmt_vec((0.0, self.range[1]))
        return [MjcfJoint(attrs)]

    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        raise ExportError(
            f"joint {self.name!r}: URDF has no ball (spherical) joint; write this model as MJCF"
        )
