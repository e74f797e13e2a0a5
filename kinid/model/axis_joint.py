"""A base class for one-DOF joints that turn about or slide along one learnable axis line.

It holds the learnable raw axis and implements the line part of the joint contract
(:meth:`~kinid.JointType.lines`, :meth:`~kinid.JointType.set_line`,
:meth:`~kinid.JointType.flip_sense`, :meth:`~kinid.JointType.conjugate`) and
:meth:`~kinid.JointType.to_spec` once, for the built-in revolute and prismatic joints and for
plugins of the same shape.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np
import torch
from torch import Tensor

from kinid.errors import ConfigError
from kinid.geometry import normalize
from kinid.model.joint_type import ROTATION, JointLine, JointType
from kinid.model.spec import JointSpec

__all__ = ["AxisJoint"]


class AxisJoint(JointType):
    """One DOF about (:data:`~kinid.model.joint_type.ROTATION`) or along a learnable axis line.

    Subclasses set :attr:`line_kind` and :attr:`line_slides`, give the line's point tensor in
    :meth:`line_point` (a parameter, or a buffer when the motion does not depend on it; it is
    written as ``JointSpec.pos``), and implement the motion. ``q`` of the flipped axis is
    ``2·ref - q`` (``T`` is unchanged), the range with it.
    """

    ndof: ClassVar[int] = 1
    line_kind: ClassVar[str] = ROTATION
    """What the DOF does about its line: turn (``ROTATION``) or slide (``TRANSLATION``)."""
    line_slides: ClassVar[bool] = False
    """Whether the point may slide along the axis without changing the motion (a hinge)."""

    def __init__(self, spec: JointSpec) -> None:
        super().__init__(spec)
        axis = spec.axis / np.linalg.norm(spec.axis)
        self.axis_raw = torch.nn.Parameter(torch.tensor(axis, dtype=torch.float64))  # (3,)

    @property
    def axis(self) -> Tensor:
        """Unit axis direction, shape ``(3,)``."""
        return normalize(self.axis_raw)

    @abc.abstractmethod
    def line_point(self) -> Tensor:
        """The ``(3,)`` tensor holding the line's point (moved in place by :meth:`set_line`)."""

    def lines(self) -> list[JointLine]:
        """The axis line through :meth:`line_point`."""
        axis = self.axis.detach().cpu().double().numpy()
        point = self.line_point().detach().cpu().double().numpy()
        return [JointLine(axis, point, self.line_kind, dof=0, slides=self.line_slides)]

    def set_line(self, k: int, axis: np.ndarray | None, point: np.ndarray) -> None:
        """Move the line; given its own axis, only the point moves (the raw axis is kept)."""
        self._line(k)
        if axis is None:
            raise ConfigError(f"joint {self.name!r} ({self.type_name}): its line needs an axis")
        target = self.line_point()
        with torch.no_grad():
            if not np.array_equal(axis, self.lines()[0].axis):  # its own axis: kept as it is
                self.axis_raw.copy_(torch.as_tensor(axis).to(self.axis_raw))
            target.copy_(torch.as_tensor(point).to(target))

    def flip_sense(self, k: int) -> tuple[float, float]:
        """Reverse the axis: q maps to ``2·ref - q`` (``Rot(-a, 2·ref - q) = Rot(a, q)``)."""
        self._line(k)
        with torch.no_grad():
            self.axis_raw.neg_()
        if self.range is not None:
            low, high = self.range
            self.range = (2.0 * self.ref - high, 2.0 * self.ref - low)
        return -1.0, 2.0 * self.ref

    def conjugate(self, motion: np.ndarray) -> bool:
        """Move the line rigidly by ``motion``; always possible."""
        line = self.lines()[0]
        self.set_line(0, motion[:3, :3] @ line.axis, motion[:3, :3] @ line.point + motion[:3, 3])
        return True

    def to_spec(self) -> JointSpec:
        """The current axis, :meth:`line_point` as ``pos``, ``ref``, ``range`` and ``attrs``."""
        return JointSpec(
            name=self.name,
            type=self.type_name,
            axis=self.axis.detach().cpu().double().numpy(),
            pos=self.line_point().detach().cpu().double().numpy(),
            ref=self.ref,
            range=self.range,
            attrs=self.attrs,
        )
