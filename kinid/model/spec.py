"""Format-neutral description of a kinematic tree, as parsed from URDF or MJCF.

Readers turn a file into a :class:`ModelSpec`; :class:`kinid.KinematicModel` turns a spec into
learnable torch parameters, and :meth:`kinid.KinematicModel.to_spec` turns the current (learned)
geometry back into a spec, which writers serialise. All numbers are float64 numpy arrays; rotations
are unit quaternions ``(w, x, y, z)``.

The pose of a frame is ``parent · Trans(pos) · Rot(quat) · J_1(q_1) · J_2(q_2) ...``: the fixed
transform, then the frame's joints in order, each acting in the frame produced by the previous one
(MuJoCo's rule for several joints in one body; a URDF link has at most one).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["JointSpec", "FrameSpec", "MimicSpec", "ModelSpec"]


def _vec(value: Any, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(n)
    return arr.copy()


@dataclass
class MimicSpec:
    """A joint that follows another one: ``q = multiplier * q_leader + offset``."""

    leader: str
    """Name of the joint that is followed (a one-DOF joint that is itself not a mimic)."""
    multiplier: float = 1.0
    """Gain on the leader's coordinate."""
    offset: float = 0.0
    """Constant added to the scaled leader coordinate."""


@dataclass
class JointSpec:
    """One joint acting on a frame.

    ``axis`` and ``pos`` are expressed in the frame the joint acts in (the body frame after the
    fixed transform and any earlier joints of the same body).
    """

    name: str
    """Joint name, unique in the model."""
    type: str
    """Registered joint-type name (``revolute``, ``prismatic``, ``ball``, ``free``...)."""
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    """Axis direction (normalised by the joint type)."""
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """A point on the joint axis / the rotation centre."""
    ref: float = 0.0
    """Coordinate value at which the joint is in the pose the file describes (MuJoCo ``ref``)."""
    range: tuple[float, float] | None = None
    """Joint limits in the joint's own units, or None when unlimited."""
    mimic: MimicSpec | None = None
    """Set when the joint follows another joint instead of owning columns of q."""
    params: dict[str, np.ndarray] = field(default_factory=dict)
    """Extra learnable parameters of third-party joint types, by name."""
    attrs: dict[str, str] = field(default_factory=dict)
    """Format attributes kept for writing back (e.g. MJCF ``damping``), not used by kinematics."""

    def __post_init__(self) -> None:
        self.axis = _vec(self.axis, 3)
        self.pos = _vec(self.pos, 3)
        self.ref = float(self.ref)
        self.params = {k: np.asarray(v, dtype=np.float64).copy() for k, v in self.params.items()}


@dataclass
class FrameSpec:
    """A node of the kinematic tree: an MJCF body or site, a URDF link."""

    name: str
    """Frame name, unique in the model."""
    parent: str | None
    """Parent frame name; None for a frame attached to the world."""
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Translation of the fixed transform from the parent frame."""
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    """Rotation (w, x, y, z) of the fixed transform from the parent frame."""
    joints: list[JointSpec] = field(default_factory=list)
    """Joints applied after the fixed transform, in order."""
    kind: str = "body"
    """``body``, ``site`` (a fixed marker frame) or ``link``."""
    attrs: dict[str, Any] = field(default_factory=dict)
    """Format data kept for writing back (geoms, inertials, visuals); unused by kinematics."""

    def __post_init__(self) -> None:
        self.pos = _vec(self.pos, 3)
        quat = _vec(self.quat, 4)
        norm = np.linalg.norm(quat)
        self.quat = quat / norm if norm > 0 else np.array([1.0, 0.0, 0.0, 0.0])


@dataclass
class ModelSpec:
    """A whole kinematic tree.

    ``frames`` is in topological order: every frame comes after its parent.
    """

    name: str
    """Model name (URDF robot name, MJCF model attribute)."""
    frames: list[FrameSpec]
    """Every frame, parents first."""
    source: str | None = None
    """The file the spec was read from, for messages."""
    world_name: str | None = None
    """Name of the world frame in the source (URDF root link name when it is a bare ``world``)."""
    attrs: dict[str, Any] = field(default_factory=dict)
    """Format data kept for writing back."""

    def frame(self, name: str) -> FrameSpec:
        """Return the frame called ``name``.

        Raises:
            UnknownNameError: No frame of that name exists.
        """
        for frame in self.frames:
            if frame.name == name:
                return frame
        from kinid.errors import UnknownNameError

        raise UnknownNameError("body", name, [f.name for f in self.frames], context=self.name)

    def joints(self) -> list[tuple[FrameSpec, JointSpec]]:
        """Every joint with the frame it acts on, in tree order."""
        return [(frame, joint) for frame in self.frames for joint in frame.joints]
