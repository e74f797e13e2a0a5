"""A third-party plugin for kinid's plugin tests: a screw joint type and a regularizer.

Screw (helical) joint ``screw``: ``T(q) = Trans(p) · Rot(a, θ) · Trans(h θ a) · Trans(-p)`` with
``θ = q - ref``: a rotation about the line through ``p`` along ``a`` coupled to a translation along
it, ``h`` metres per radian. Axis, point and pitch ``h`` are learnable; the pitch forms its own
parameter group ``pitch``. URDF has no screw joint, so it is written as a revolute joint followed
by a prismatic joint that mimics it.

Regularizer ``l2q``: the plain autoencoder loss plus ``weight · mean_f ‖q_f - q̄‖²``, the mean over
the batch's frames of the squared distance of the encoded coordinates from their batch mean (the
summed per-coordinate variance): a ridge penalty that shrinks spurious spread of the angles
towards the batch's mean posture. Its default weight is :attr:`L2QRegularizer.default_weight`.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

import kinid
from kinid.errors import ConfigError, ExportError
from kinid.geometry import (
    homogeneous,
    normalize,
    np_axis_angle_quat,
    np_quat_to_matrix,
    rodrigues,
    translation,
)
from kinid.identify.learning.encoder import Latent
from kinid.identify.learning.regularizer import Regularizer, RegularizerContext
from kinid.model.joint_element import JointElement
from kinid.model.joint_type import AXES, POSITIONS, ROTATION, JointLine, JointType, UrdfStep
from kinid.model.spec import JointSpec


class ScrewJoint(JointType):
    """Helical joint with a learnable pitch (metres per radian)."""

    type_name = "screw"
    aliases = ("helical",)
    mjcf_types = ("screw",)
    urdf_types = ("screw",)
    ndof = 1
    angular = True
    parameter_groups = {"axis_raw": AXES, "point": POSITIONS, "pitch": "pitch"}

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        self.axis_raw = torch.nn.Parameter(torch.tensor(spec.axis / np.linalg.norm(spec.axis)))
        self.point = torch.nn.Parameter(torch.tensor(spec.pos))
        pitch = spec.params.get("pitch", np.array(0.01))
        self.pitch = torch.nn.Parameter(torch.tensor(float(pitch), dtype=torch.float64))

    @classmethod
    def read_spec(cls, spec: JointSpec, element: JointElement) -> JointSpec:
        if "pitch" in element.attrs:
            try:
                spec.params["pitch"] = np.array(float(element.attrs["pitch"]))
            except ValueError:
                raise element.error(f"pitch={element.attrs['pitch']!r} is not a number") from None
        return spec

    def lines(self) -> list[JointLine]:
        """The screw axis: rotation about it with ``pitch`` metres per radian along it."""
        axis = normalize(self.axis_raw).detach().double().numpy()
        point = self.point.detach().double().numpy()
        pitch = float(self.pitch.detach())
        return [JointLine(axis, point, ROTATION, dof=0, pitch=pitch, slides=True)]

    def set_line(self, k, axis, point):
        self._line(k)
        if axis is None:
            raise ConfigError(f"joint {self.name!r} (screw): its line needs an axis")
        with torch.no_grad():
            if not np.array_equal(axis, self.lines()[0].axis):  # its own axis: kept as it is
                self.axis_raw.copy_(torch.as_tensor(axis).to(self.axis_raw))
            self.point.copy_(torch.as_tensor(point).to(self.point))

    def flip_sense(self, k):
        """``Rot(-a, -θ) = Rot(a, θ)`` and ``h·(-θ)·(-a) = h·θ·a``: q maps to ``2·ref - q``."""
        self._line(k)
        with torch.no_grad():
            self.axis_raw.neg_()
        if self.range is not None:
            self.range = (2.0 * self.ref - self.range[1], 2.0 * self.ref - self.range[0])
        return -1.0, 2.0 * self.ref

    def conjugate(self, motion):
        line = self.lines()[0]
        self.set_line(0, motion[:3, :3] @ line.axis, motion[:3, :3] @ line.point + motion[:3, 3])
        return True

    def transform(self, q):
        axis = normalize(self.axis_raw)
        theta = q[:, 0] - self.ref
        rot = rodrigues(axis, theta)
        trans = self.point - rot @ self.point + (self.pitch * theta)[:, None] * axis
        return rot, trans

    def to_spec(self) -> JointSpec:
        return JointSpec(
            name=self.name,
            type=self.type_name,
            ref=self.ref,
            range=self.range,
            axis=normalize(self.axis_raw).detach().double().numpy(),
            pos=self.point.detach().double().numpy(),
            params={"pitch": self.pitch.detach().double().numpy()},
        )

    def to_mjcf(self):
        raise ExportError(f"joint {self.name!r}: MuJoCo has no screw joint")

    def to_urdf(self):
        spec = self.to_spec()
        pitch = float(spec.params["pitch"])
        unref = np_quat_to_matrix(np_axis_angle_quat(spec.axis, -self.ref))
        turn = UrdfStep(origin=homogeneous(unref, spec.pos), type="continuous", axis=spec.axis)
        slide = UrdfStep(
            origin=np.eye(4),
            type="prismatic",
            axis=spec.axis,
            limits=(-1e3, 1e3),
            mimic=(self.name, pitch, -pitch * self.ref),
        )
        return [turn, slide], translation(-spec.pos)


@kinid.hookimpl
def register_joint_types(register):
    """Register the screw joint type."""
    register(ScrewJoint)


class L2QRegularizer(Regularizer):
    """AE + the mean squared deviation of the encoded coordinates from their batch mean."""

    name = "l2q"
    description = "AE + mean_f ‖q_f - mean(q)‖² of the encoded angles (ridge on their spread)"
    default_weight = 1e-3

    def penalty(self, latent: Latent, context: RegularizerContext) -> Tensor:
        q = latent.mean  # (b, n_dof)
        measured = context.mask.any(-1).to(q.dtype)  # (b,): frames with any measured body
        count = measured.sum().clamp(min=1)
        mean = (q * measured[:, None]).sum(0) / count
        squared = (q - mean).square().sum(-1)  # (b,)
        return (squared * measured).sum() / count


@kinid.hookimpl
def register_regularizers(register):
    """Register the l2q regularizer."""
    register(L2QRegularizer)
