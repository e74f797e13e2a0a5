"""Canonical gauges: one unique model for the many that explain the data equally well.

The geometry of a tracked chain has directions the measurements cannot see:

- **point along the axis**: a hinge's point can slide along its axis line;
- **axis sign**: ``(a, q)`` and ``(-a, 2·ref - q)`` give the same motion;
- **angle offset**: ``q → q + τ`` of the last moving joint above a tracked body is undone by
  rotating that body's tracker offset about the joint line (the cluster's orientation on its
  segment is unknown).

:func:`canonicalize` fixes each of them by a rule, without changing any prediction, through the
joint contract of :class:`kinid.JointType` (it never looks at a joint's parameters):

- the point of every line that may slide (:attr:`kinid.model.joint_type.JointLine.slides`: a
  hinge's) is the point of the line closest to the origin of the joint's frame (the child
  body's frame in both URDF and MJCF), which is also the point the report gives; a point the
  motion fixes (the centre of intersecting axes, of a ball) stays where it is;
- every axis keeps the sense it had in the start model (:meth:`kinid.JointType.flip_sense`);
- the angle offset of a hinge (one DOF, a pure rotation about one line) is chosen so that the
  child's tracker offset has no twist about the joint axis relative to its starting rotation:
  ``q = 0`` means the cluster sits, about the joint axis, where the start model put it (the body
  frame for ``--init file``). Joints below turn with the tracker
  (:meth:`kinid.JointType.conjugate`); where one cannot, the offset is left alone.

Angle offsets of joints further up a multi-joint path (e.g. a 6-DOF arm tracked only at base and
flange), and of multi-DOF joints, trade with the geometry of the joints below them, which the
report does not give as gauge-free; they are left where the run put them. The sense of a mimic
joint's axis is left as it is (its coordinate is its leader's).

A coordinate with joint readings has neither gauge: its sense and zero are the reading's. Its
offset is folded into the joint's origin instead (:mod:`kinid.identify.gauges.calibration`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from kinid.geometry import homogeneous, np_matrix_to_quat
from kinid.model.joint_type import JointLine, hinge_line
from kinid.model.kinematic_model import TRACKER

__all__ = ["GaugeFix", "canonicalize", "rotation_about_line", "twist_angle"]


@dataclass
class GaugeFix:
    """What :func:`canonicalize` changed.

    Attributes:
        scale: ``(n_dof,)`` factor of each coordinate (``-1`` where an axis was flipped).
        offset: ``(n_dof,)`` added after scaling: ``q_new = scale · q_old + offset``.
        slid_mm: Per line whose point may slide (a hinge's), how far it moved along the axis
            (mm); keyed by joint name, ``name[k]`` for line ``k`` of a joint with several.
        flipped: Lines whose axis sense was restored (named the same way).
        angle_offset_deg: Per hinge directly above a tracked body, the offset taken out of its
            angle (deg).
        readings: Per read coordinate, what :func:`kinid.identify.gauges.calibration.
            fold_readings` did with its offset.
    """

    scale: np.ndarray
    offset: np.ndarray
    slid_mm: dict[str, float] = field(default_factory=dict)
    flipped: list[str] = field(default_factory=list)
    angle_offset_deg: dict[str, float] = field(default_factory=dict)
    readings: dict[str, dict] = field(default_factory=dict)

    @property
    def changes_angles(self) -> bool:
        """Whether any coordinate changed."""
        return bool(np.any(self.scale != 1.0) or np.any(self.offset != 0.0))

    def as_dict(self) -> dict:
        """JSON-ready summary (``report.json``'s ``gauge``)."""
        return {
            "rules": {
                "point": "closest to the origin of the joint's frame",
                "axis_sign": "as in the start model",
                "angle_offset": "no twist of the child's tracker offset about the axis, "
                "relative to its starting rotation",
            },
            "point_slid_mm": {k: round(v, 6) for k, v in self.slid_mm.items()},
            "axis_flipped": list(self.flipped),
            "angle_offset_deg": {k: round(v, 6) for k, v in self.angle_offset_deg.items()},
            **({"readings_folded": self.readings} if self.readings else {}),
        }


def twist_angle(rotation: np.ndarray, axis: np.ndarray) -> float:
    """Angle ``τ`` of the twist in ``rotation = R(axis, τ) · S`` with ``S`` a swing (⟂ axis).

    Args:
        rotation: ``(3, 3)`` rotation matrix.
        axis: ``(3,)`` unit axis.

    Returns:
        ``τ`` in radians, in ``(-π, π]``.
    """
    quat = np_matrix_to_quat(rotation)  # (w, x, y, z)
    along = float(quat[1:] @ axis)
    return float(2.0 * math.atan2(along, quat[0])) if (along or quat[0]) else 0.0


def _label(name: str, k: int, lines: list[JointLine]) -> str:
    """A joint's name for its only line, ``name[k]`` for line ``k`` of several."""
    return name if len(lines) == 1 else f"{name}[{k}]"


def rotation_about_line(axis: np.ndarray, point: np.ndarray, angle: float) -> np.ndarray:
    """``(4, 4)`` rotation by ``angle`` (radians) about a line (``point``, ``axis``)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
    return homogeneous(rot, point - rot @ point)


def canonicalize(model, start, chain) -> GaugeFix:
    """Move ``model`` (in place) to its canonical gauge; predictions do not change.

    Args:
        model: The identified :class:`kinid.KinematicModel` (with trackers).
        start: The start model (same joints; its axes give the sense, its tracker offsets the
            reference rotation; trackers it lacks count as the body frame).
        chain: The :class:`kinid.identify.chain.TrackedChain` of the run (which trackers are
            learnable).

    Returns:
        What changed, including the map of the coordinates ``q_new = scale · q_old + offset``
        that the angles and the encoder must follow.
    """
    n_dof = model.n_dof
    fix = GaugeFix(scale=np.ones(n_dof), offset=np.zeros(n_dof))
    start_joints = start.joints()
    readings = getattr(chain, "readings", None)
    read = set() if readings is None else set(readings.columns)
    with torch.no_grad():
        for name, module in model.joints().items():
            reference = start_joints.get(name)
            if not read & set(model.joint_columns(name)):
                _restore_senses(model, name, module, reference, fix)
            _slide_points(name, module, fix)
        for body, tracker in zip(chain.bodies, chain.trackers, strict=True):
            if chain.anchor is not None and body == chain.bodies[chain.anchor]:
                continue
            _fix_angle_offset(model, start, body, tracker, fix, read)
    return fix


def _restore_senses(model, name: str, module, reference, fix: GaugeFix) -> None:
    """Flip each axis of ``module`` whose sense differs from the start model's."""
    columns = model.joint_columns(name)
    lines = module.lines()
    start_lines = [] if reference is None else reference.lines()
    if not columns or len(start_lines) != len(lines):
        return  # a mimic joint (its coordinate is its leader's), or another type
    for k, (line, before) in enumerate(zip(lines, start_lines, strict=True)):
        if line.axis is None or before.axis is None or line.dof is None:
            continue
        if float(line.axis @ before.axis) >= 0:
            continue
        scale, offset = module.flip_sense(k)
        column = columns[line.dof]
        fix.scale[column] *= scale
        fix.offset[column] = scale * fix.offset[column] + offset
        fix.flipped.append(_label(name, k, lines))


def _slide_points(name: str, module, fix: GaugeFix) -> None:
    """Put the point of each sliding line at the line's point closest to the frame's origin."""
    lines = module.lines()
    for k, line in enumerate(lines):
        if not line.slides or line.axis is None:
            continue
        axis = torch.as_tensor(line.axis)
        along = float(torch.as_tensor(line.point) @ axis)
        module.set_line(k, line.axis, (torch.as_tensor(line.point) - along * axis).numpy())
        fix.slid_mm[_label(name, k, lines)] = abs(along) * 1000.0


def _last_hinge_above(model, body: str) -> tuple[str, str, list[str], JointLine] | None:
    """``(joint, frame owning it, frames from below it down to body, its line)`` or None.

    The joint must be the last moving joint above ``body`` and a hinge turning purely about its
    line (a screw's angle offset would also slide the tracker along the axis).
    """
    below: list[str] = []
    frame = body
    while frame is not None:
        joints = model.frame_joint_names(frame)
        moving = [j for j in joints if model.joint(j).ndof]
        if moving:
            joint = moving[-1]
            line = hinge_line(model.joint(joint))
            if line is None or line.pitch != 0.0 or joints[-1] != joint:
                return None  # not a hinge, or constant joints after it in its body
            return joint, frame, list(reversed(below)), line
        below.append(frame)
        frame = model.parent(frame)
    return None


def _fix_angle_offset(
    model, start, body: str, tracker: str, fix: GaugeFix, read: set[int] = frozenset()
) -> None:
    found = _last_hinge_above(model, body)
    if found is None:
        return
    joint, owner, path, line = found
    if model.mimic_of(joint) is not None or read & set(model.joint_columns(joint)):
        return  # a mimic's coordinate is its leader's; a read one's zero is the reading's
    index = {n: i for i, n in enumerate(model.frame_names)}
    tracker_transform = model.frame_transforms[index[tracker]]
    if not tracker_transform.quat_raw.requires_grad:
        return  # a fixed (known) tracker: the data fix the angle
    # kinid applies a body's joints in order in its frame, so a hinge's line is also its line in
    # the owner's frame after the joint (a rotation about a line leaves the line in place)
    axis_o, point_o = line.axis, line.point
    down = np.eye(4)  # the body's frame in the owner's
    for frame in path:
        down = down @ model.frame_transforms[index[frame]].matrix()
    up = np.linalg.inv(down)
    axis_b = up[:3, :3] @ axis_o
    start_index = {n: i for i, n in enumerate(start.frame_names)}
    start_rot = np.eye(3)
    if tracker in start_index:
        start_rot = start.frame_transforms[start_index[tracker]].matrix()[:3, :3]
    tau = twist_angle(tracker_transform.matrix()[:3, :3] @ start_rot.T, axis_b)
    if abs(tau) < 1e-15:
        return
    # Rot(q) = Rot(q + τ)·Rot(-τ): the content of the owner after the joint turns by -τ
    turn = rotation_about_line(axis_o, point_o, -tau)
    saved = {key: value.clone() for key, value in model.state_dict().items()}
    with torch.no_grad():
        if not _carry(model, owner, turn, index):
            model.load_state_dict(saved)  # a joint below cannot carry the turn: undo
            return
    column = model.joint_columns(joint)[line.dof]
    fix.offset[column] += tau
    fix.angle_offset_deg[joint] = math.degrees(tau)


def _carry(model, frame: str, turn: np.ndarray, index: dict[str, int]) -> bool:
    """Carry ``turn`` (applied in ``frame`` after its joints) into its subtree, in place.

    A tracker below absorbs it (its offset is learnable); a body passes it on through its fixed
    transform and its joints, which move rigidly with it (:meth:`kinid.JointType.conjugate`:
    their coordinates keep their meaning). Returns False when a joint below cannot; the caller
    then restores the model.
    """
    parent = index[frame]
    for child, parent_index in enumerate(model._parents):
        if parent_index != parent:
            continue
        name = model.frame_names[child]
        transform = model.frame_transforms[child]
        if model.frame_kind(name) == TRACKER:
            transform.set_matrix(turn @ transform.matrix())
            continue
        fixed = transform.matrix()
        inner = np.linalg.inv(fixed) @ turn @ fixed
        for joint_name in model.frame_joint_names(name):
            joint = model.joint(joint_name)
            if joint.ndof == 0 and not joint.floating:
                constant = np.eye(4)
                rot, trans = joint.transform(torch.zeros(1, 0, dtype=torch.float64))
                constant[:3, :3] = rot[0].detach().cpu().double().numpy()
                constant[:3, 3] = trans[0].detach().cpu().double().numpy()
                inner = np.linalg.inv(constant) @ inner @ constant
                continue
            if joint.floating or not joint.conjugate(inner):
                return False
        if not _carry(model, name, inner, index):
            return False
    return True
