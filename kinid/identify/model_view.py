"""What a plugin may know about the model it is trained on: joints, q columns, limits, readings.

An encoder (:attr:`kinid.EncoderContext.model`) and a regularizer
(:attr:`kinid.RegularizerContext.model`, and :meth:`kinid.Regularizer.bind` once before
training) see the model through a :class:`ModelView`: a frozen, tensor-free description of the
joints in the order of q's columns. It is built from the model and the recording the run binds it
to, so a plugin never has to re-read the model file:

.. code-block:: python

    column = context.model.column("knee")          # q[:, column] is the knee angle
    lower, upper = context.model.joint("knee").limits[0]
    read = context.model.read_coordinates          # columns the robot's readings give

A name that is not in the model raises :class:`kinid.UnknownNameError` listing the valid names.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from kinid.errors import UnknownNameError

__all__ = ["JointView", "ModelView"]


@dataclass(frozen=True)
class JointView:
    """One joint of the model as a plugin sees it.

    Attributes:
        name: The joint's name in the model file.
        type_name: Its joint type (``revolute``, ``ball``, a plugin's type...).
        body: The body (frame) the joint moves.
        columns: Its columns of q, in order; empty for fixed, floating and mimic joints.
        coordinates: The names of those columns (a multi-DOF joint has one per DOF).
        dof_kinds: Per column, ``"rotation"`` (q in radians) or ``"translation"`` (metres).
        limits: Per column, ``(lower, upper)`` in q's units, or None where unlimited.
        read: Per column, whether the recording's joint readings give it.
        mimic: ``(leader joint, multiplier, offset)`` for a mimic joint, else None.
        floating: Whether it is a free/floating joint (the measured poses drive it).
    """

    name: str
    type_name: str
    body: str
    columns: tuple[int, ...]
    coordinates: tuple[str, ...]
    dof_kinds: tuple[str, ...]
    limits: tuple[tuple[float, float] | None, ...]
    read: tuple[bool, ...]
    mimic: tuple[str, float, float] | None = None
    floating: bool = False

    @property
    def ndof(self) -> int:
        """Number of q columns the joint owns."""
        return len(self.columns)


@dataclass(frozen=True)
class ModelView:
    """The model an identification run trains, as plugins see it.

    Attributes:
        name: The model's name.
        source: The model file, or None.
        joints: Every joint in tree order, fixed, floating and mimic ones included.
        coordinates: The names of q's columns, in order.
        tracked: The recorded bodies, in the order of a batch's second dimension
            (``Batch.poses[:, i]`` is ``tracked[i]``).
        points: The recorded bodies measured by position only (a laser tracker's reflector).
        read_coordinates: The coordinates the recording's joint readings give, in q order.
    """

    name: str
    source: str | None
    joints: tuple[JointView, ...]
    coordinates: tuple[str, ...]
    tracked: tuple[str, ...] = ()
    points: tuple[str, ...] = ()
    read_coordinates: tuple[str, ...] = ()

    @classmethod
    def of_model(
        cls,
        model,
        tracked: Sequence[str] = (),
        points: Iterable[str] = (),
        read: Iterable[str] = (),
    ) -> ModelView:
        """The view of a :class:`kinid.KinematicModel` bound to a recording's bodies.

        Args:
            model: The model.
            tracked: The recorded bodies, in batch order.
            points: Those measured by position only.
            read: The coordinates with joint readings.
        """
        read_set = set(read)
        names = list(model.joint_names)
        joints = []
        for body in model.frame_names:
            for joint_name in model.frame_joint_names(body):
                module = model.joint(joint_name)
                columns = tuple(model.joint_columns(joint_name))
                kinds = tuple(module.dof_kinds()) if columns else ()
                limits = tuple(module.dof_limits()) if columns else ()
                joints.append(
                    JointView(
                        name=joint_name,
                        type_name=module.type_name,
                        body=body,
                        columns=columns,
                        coordinates=tuple(names[c] for c in columns),
                        dof_kinds=kinds,
                        limits=tuple(None if lim is None else _pair(lim) for lim in limits),
                        read=tuple(names[c] in read_set for c in columns),
                        mimic=model.mimic_of(joint_name),
                        floating=bool(module.floating),
                    )
                )
        return cls(
            name=model.name,
            source=None if model.source is None else str(model.source),
            joints=tuple(joints),
            coordinates=tuple(names),
            tracked=tuple(tracked),
            points=tuple(p for p in tracked if p in set(points)),
            read_coordinates=tuple(n for n in names if n in read_set),
        )

    @classmethod
    def of_chain(cls, chain) -> ModelView:
        """The view of a :class:`kinid.identify.chain.TrackedChain`'s model and recording."""
        read = () if chain.readings is None else chain.readings.names
        return cls.of_model(chain.model, chain.bodies, chain.points, read)

    @property
    def n_dof(self) -> int:
        """Number of q columns."""
        return len(self.coordinates)

    def _where(self) -> str:
        return f"model {self.source or self.name}"

    def joint(self, name: str) -> JointView:
        """The joint called ``name``.

        Raises:
            UnknownNameError: No such joint (the message lists the model's joints).
        """
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise UnknownNameError("joint", name, [j.name for j in self.joints], self._where())

    def column(self, coordinate: str) -> int:
        """The column of q named ``coordinate`` (a one-DOF joint's name, or ``joint.suffix``).

        Raises:
            UnknownNameError: No such coordinate (the message lists q's columns).
        """
        try:
            return self.coordinates.index(coordinate)
        except ValueError:
            raise UnknownNameError(
                "joint coordinate", coordinate, self.coordinates, self._where()
            ) from None

    def body_index(self, body: str) -> int:
        """The position of a recorded body in a batch (``Batch.poses[:, index]``).

        Raises:
            UnknownNameError: The body is not recorded (lists the recorded bodies).
        """
        try:
            return self.tracked.index(body)
        except ValueError:
            raise UnknownNameError("recorded body", body, self.tracked, self._where()) from None

    def coordinate_joint(self, coordinate: str) -> JointView:
        """The joint that owns the column ``coordinate``."""
        column = self.column(coordinate)
        return next(j for j in self.joints if column in j.columns)

    def dof_kinds(self) -> tuple[str, ...]:
        """Per column of q, ``"rotation"`` or ``"translation"``."""
        kinds = [""] * self.n_dof
        for joint in self.joints:
            for column, kind in zip(joint.columns, joint.dof_kinds, strict=True):
                kinds[column] = kind
        return tuple(kinds)

    def limits(self, dtype: torch.dtype = torch.float64) -> Tensor:
        """``(n_dof, 2)`` lower/upper limits of q's columns, ``±inf`` where unlimited."""
        out = torch.full((self.n_dof, 2), math.inf, dtype=dtype)
        out[:, 0] = -math.inf
        for joint in self.joints:
            for column, limit in zip(joint.columns, joint.limits, strict=True):
                if limit is not None:
                    out[column] = torch.tensor(limit, dtype=dtype)
        return out

    def read_mask(self) -> Tensor:
        """``(n_dof,)`` True for the columns the joint readings give."""
        read = set(self.read_coordinates)
        return torch.tensor([name in read for name in self.coordinates], dtype=torch.bool)


def _pair(limit) -> tuple[float, float]:
    lower, upper = limit
    return float(lower), float(upper)
