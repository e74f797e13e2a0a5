"""The calibrated model in the gauge closest to the robot's file: corrections in the joint origins.

A robot's description puts each joint at its link's origin on a fixed axis (URDF ``<origin>`` and
``<axis>``); the controller gives raw readings. After the refinement the identified hinge has
moved its line a little, and its coordinate reads ``q = s · r + o``. :func:`fold_readings`
rewrites each such hinge, without changing any prediction, so that

- its line is the start model's line again (the same ``<axis>`` and pivot in its frame), and the
  identified tilt and shift of the line are a small change of the joint's origin (the fixed
  transform ``F`` of its frame) instead: ``F ← F · M`` with ``M`` the rigid motion taking the
  start line onto the identified one (the least one: no twist about the axis, no slide along
  it), and the frames below ``F`` (child links, trackers) get ``M⁻¹`` in front;
- its offset is folded into that origin, ``F ← F · Rot(line, o)``, so the exported model fed the
  robot's raw readings ``r`` (times ``s`` when the scale is learned) predicts the measurements;
  the offset becomes 0.

A read hinge qualifies when it is the only joint of its frame. Others keep their lines and
offsets (the report says so); a learned scale cannot be folded (neither URDF nor MJCF has one)
and is reported.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from kinid.geometry import homogeneous
from kinid.identify.functional import rotation_between, rotation_vectors
from kinid.model.joint_type import hinge_line

__all__ = ["fold_readings", "joint_of_column"]


def _about_line(axis: np.ndarray, point: np.ndarray, angle: float) -> np.ndarray:
    """``(4, 4)`` rotation by ``angle`` about the line through ``point`` along ``axis``."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
    return homogeneous(rot, point - rot @ point)


def fold_readings(model, start, chain) -> dict[str, dict]:
    """Fold each read hinge's line change and offset into its origin (in place).

    Args:
        model: The identified model (with trackers).
        start: The start model (the robot's file): its lines are put back.
        chain: The run's :class:`kinid.identify.chain.TrackedChain` (its readings' offsets are
            zeroed where folded).

    Returns:
        Per read joint: ``{"offset_deg" (or "offset_mm"), "scale", "folded", "origin_moved_mm",
        "origin_turned_deg"}``; ``folded`` False (with ``reason``) where the joint was left
        as it is.
    """
    readings = chain.readings
    if readings is None:
        return {}
    out: dict[str, dict] = {}
    index = {n: i for i, n in enumerate(model.frame_names)}
    start_joints = start.joints()
    owners = {j: f for f in model.frame_names for j in model.frame_joint_names(f)}
    for k, (column, name) in enumerate(zip(readings.columns, readings.names, strict=True)):
        joint = joint_of_column(model, column)
        module = model.joint(joint)
        offset = float(readings.offset.detach()[k])
        line = hinge_line(module)
        angular = bool(module.angular)
        entry: dict = {
            "joint": joint,
            "offset_deg" if angular else "offset_mm": math.degrees(offset)
            if angular
            else 1e3 * offset,
            "scale": float(readings.scale.detach()[k]),
            "folded": False,
        }
        out[name] = entry
        frame = owners[joint]
        before = start_joints.get(joint)
        reference = None if before is None else hinge_line(before)
        if line is None or reference is None or line.pitch != 0.0:
            entry["reason"] = "not a hinge: the offset stays in the reading's map"
            continue
        if model.frame_joint_names(frame) != [joint] or model.mimic_of(joint) is not None:
            entry["reason"] = "its body has other joints: the offset stays in the reading's map"
            continue
        a0, p0 = np.asarray(reference.axis), np.asarray(reference.point)
        a, p = np.asarray(line.axis), np.asarray(line.point)
        p = p + a * float((p0 - p) @ a)  # the identified line's point nearest the file's pivot
        motion = homogeneous(rotation_between(a0, a), np.zeros(3))
        motion[:3, 3] = p - motion[:3, :3] @ p0  # takes the file line onto the identified one
        transform = model.frame_transforms[index[frame]]
        with torch.no_grad():
            inverse = np.linalg.inv(motion)
            for child, parent in enumerate(model._parents):
                if parent == index[frame]:
                    below = model.frame_transforms[child]
                    below.set_matrix(inverse @ below.matrix())
            origin = transform.matrix()
            transform.set_matrix(origin @ motion @ _about_line(a0, p0, offset))
            module.set_line(_line_index(module, line), a0, p0)
            readings.offset[k] = 0.0
        change = np.linalg.inv(origin) @ transform.matrix()
        entry["folded"] = True
        entry["origin_moved_mm"] = float(1e3 * np.linalg.norm(change[:3, 3]))
        entry["origin_turned_deg"] = float(
            np.degrees(np.linalg.norm(rotation_vectors(change[None, :3, :3])[0]))
        )
    return out


def _line_index(module, line) -> int:
    """The index of ``line`` among the joint's lines."""
    for k, candidate in enumerate(module.lines()):
        if candidate.dof == line.dof and candidate.kind == line.kind:
            return k
    return 0


def joint_of_column(model, column: int) -> str:
    """The name of the joint whose coordinates include q column ``column``."""
    for name in model.joints():
        if column in model.joint_columns(name):
            return name
    raise KeyError(column)
