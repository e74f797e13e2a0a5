"""Free joint (MJCF ``free``/``<freejoint>``, URDF ``floating``): a floating base.

It owns no columns of q. Without a measured pose the body stays at its pose in the file (MuJoCo's
qpos0); :meth:`kinid.KinematicModel.forward` takes ``root_poses={body: (m, 4, 4)}`` to place it,
as MuJoCo places a free body at its qpos. As a function of a 6-vector ``(x, y, z, rx, ry, rz)`` —
translation, then rotation vector — its transform is ``(exp([r]×), x)``.
"""

from __future__ import annotations

import numpy as np
from torch import Tensor

from kinid.geometry import so3_exp
from kinid.model.joint_type import ROTATION, TRANSLATION, JointType, MjcfJoint, UrdfStep
from kinid.model.spec import JointSpec


class FreeJoint(JointType):
    """Six-DOF floating base driven by measured poses."""

    type_name = "free"
    description = "floating base driven by measured poses (MJCF free, URDF floating)"
    aliases = ("floating",)
    mjcf_types = ("free",)
    urdf_types = ("floating",)
    ndof = 6
    dof_suffixes = (".x", ".y", ".z", ".rx", ".ry", ".rz")
    floating = True

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        self._axis = spec.axis

    def dof_kinds(self) -> tuple[str, ...]:
        """Translation ``x, y, z`` (metres), then the rotation vector (radians)."""
        return (TRANSLATION,) * 3 + (ROTATION,) * 3

    def transform(self, q: Tensor) -> tuple[Tensor, Tensor]:
        return so3_exp(q[:, 3:6]), q[:, 0:3]

    def to_spec(self) -> JointSpec:
        return JointSpec(name=self.name, type=self.type_name, axis=self._axis, attrs=self.attrs)

    def to_mjcf(self) -> list[MjcfJoint]:
        return [MjcfJoint({"name": self.name, "type": "free"})]

    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        return [UrdfStep(origin=np.eye(4), type="floating")], np.eye(4)
