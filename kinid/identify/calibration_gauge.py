"""The calibrated model in the gauge closest to the robot's file: corrections in the origins.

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

A read slide is folded the same way (its direction, and ``F ← F · Trans(axis · o)``). A read
hinge or slide qualifies when it is the only joint of its frame and no mimic joint follows it
(whose coordinate would move with the offset). Others keep their lines and offsets (the report
says so); a learned scale cannot be folded (neither URDF nor MJCF has one)
and is reported.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from kinid.geometry import homogeneous
from kinid.identify.functional import rotation_between, rotation_vectors
from kinid.identify.gauge import rotation_about_line
from kinid.model.joint_type import ROTATION

__all__ = ["fold_readings", "joint_of_column"]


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
        angular = bool(module.angular)
        entry: dict = {
            "joint": joint,
            ("offset_deg" if angular else "offset_mm"): (
                math.degrees(offset) if angular else 1e3 * offset
            ),
            "scale": float(readings.scale.detach()[k]),
            "folded": False,
        }
        out[name] = entry
        frame = owners[joint]
        line, reference = _single_line(module), _single_line(start_joints.get(joint))
        if line is None or reference is None or line.kind != reference.kind:
            entry["reason"] = "not a hinge or a slide: the offset stays in the reading's map"
            continue
        if model.frame_joint_names(frame) != [joint] or model.mimic_of(joint) is not None:
            entry["reason"] = "its body has other joints: the offset stays in the reading's map"
            continue
        if any((model.mimic_of(other) or ("",))[0] == joint for other in model.joints()):
            entry["reason"] = "a mimic joint follows it: the offset stays in the reading's map"
            continue
        a0, p0 = np.asarray(reference.axis), np.asarray(reference.point)
        a, p = np.asarray(line.axis), np.asarray(line.point)
        motion = homogeneous(rotation_between(a0, a), np.zeros(3))
        if line.kind == ROTATION:  # also the shift taking the file's pivot onto the line
            p = p + a * float((p0 - p) @ a)  # the identified line's point nearest the pivot
            motion[:3, 3] = p - motion[:3, :3] @ p0
            fold = rotation_about_line(a0, p0, offset)
        else:  # a slide: only its direction matters
            p = p0
            fold = homogeneous(np.eye(3), a0 * offset)
        transform = model.frame_transforms[index[frame]]
        with torch.no_grad():
            inverse = np.linalg.inv(motion)
            for child, parent in enumerate(model._parents):
                if parent == index[frame]:
                    below = model.frame_transforms[child]
                    below.set_matrix(inverse @ below.matrix())
            origin = transform.matrix()
            transform.set_matrix(origin @ motion @ fold)
            module.set_line(0, a0, p0)
            readings.offset[k] = 0.0
        change = np.linalg.inv(origin) @ transform.matrix()
        entry["folded"] = True
        entry["origin_moved_mm"] = float(1e3 * np.linalg.norm(change[:3, 3]))
        entry["origin_turned_deg"] = float(
            np.degrees(np.linalg.norm(rotation_vectors(change[None, :3, :3])[0]))
        )
    return out


def _single_line(module):
    """The joint's only line when it is a plain hinge or slide of one coordinate, else None."""
    if module is None or module.ndof != 1:
        return None
    lines = module.lines()
    if len(lines) != 1 or lines[0].axis is None or lines[0].pitch != 0.0:
        return None
    return lines[0]


def joint_of_column(model, column: int) -> str:
    """The name of the joint whose coordinates include q column ``column``."""
    for name in model.joints():
        if column in model.joint_columns(name):
            return name
    raise KeyError(column)
