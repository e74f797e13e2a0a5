"""Fixed joint (URDF ``fixed``): no motion; it keeps the joint's name across a URDF round trip.

MJCF has no fixed joint element (a body without joints is welded to its parent), so it writes
nothing there.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from kinid.model.joint_type import JointType, MjcfJoint, UrdfStep
from kinid.model.spec import JointSpec


class FixedJoint(JointType):
    """A named weld with no degrees of freedom."""

    type_name = "fixed"
    description = "no motion: a rigid connection (URDF fixed)"
    aliases = ("weld",)
    urdf_types = ("fixed",)
    ndof = 0
    dof_suffixes = ()

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        self._axis = spec.axis

    def conjugate(self, motion: np.ndarray) -> bool:
        """The identity stays the identity under any rigid move."""
        return True

    def transform(self, q: Tensor) -> tuple[Tensor, Tensor]:
        m = q.shape[0]
        rot = torch.eye(3, dtype=q.dtype, device=q.device).expand(m, 3, 3)
        return rot, torch.zeros(m, 3, dtype=q.dtype, device=q.device)

    def to_spec(self) -> JointSpec:
        return JointSpec(name=self.name, type=self.type_name, axis=self._axis, attrs=self.attrs)

    def to_mjcf(self) -> list[MjcfJoint]:
        return []

    def to_urdf(self) -> tuple[list[UrdfStep], np.ndarray]:
        return [UrdfStep(origin=np.eye(4), type="fixed")], np.eye(4)
