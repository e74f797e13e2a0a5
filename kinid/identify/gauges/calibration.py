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
from kinid.identify.gauges.canonical import rotation_about_line
from kinid.identify.start.functional import rotation_between, rotation_vectors
from kinid.model.joint_type import ROTATION

__all__ = ["fold_into_origin", "fold_readings", "joint_of_column"]


def fold_readings(model, start, chain) -> dict[str, dict]:
    """Fold each read hinge's line change and offset into its origin (in place).

    Args:
        model: The identified model (with trackers).
        start: The start model (the robot's file): its lines are put back.
        chain: The run's :class:`kinid.identify.chain.TrackedChain` (its readings' offsets are
            zeroed where folded).

    Returns:
        Per read joint: ``{"joint", "offset_deg" (or "offset_mm"), "scale", "folded",
        "origin_moved_mm", "origin_turned_deg"}``; ``folded`` False (with ``reason``) where
        the joint was left as it is.
    """
    readings = chain.readings
    if readings is None:
        return {}
    out: dict[str, dict] = {}
    start_joints = start.joints()
    for k, (column, name) in enumerate(zip(readings.columns, readings.names, strict=True)):
        joint = joint_of_column(model, column)
        offset = float(readings.offset.detach()[k])
        angular = bool(model.joint(joint).angular)
        entry: dict = {
            "joint": joint,
            ("offset_deg" if angular else "offset_mm"): (
                math.degrees(offset) if angular else 1e3 * offset
            ),
            "scale": float(readings.scale.detach()[k]),
        }
        entry.update(fold_into_origin(model, joint, offset, _single_line(start_joints.get(joint))))
        if entry["folded"]:
            with torch.no_grad():
                readings.offset[k] = 0.0
        out[name] = entry
    return out


def fold_into_origin(model, joint: str, offset: float, start_line=None) -> dict:
    """Fold a coordinate offset (and the line's change from ``start_line``) into the origin.

    Afterwards ``T(q)`` of the model equals ``T(q + offset)`` before, for every ``q``: the
    joint's frame transform becomes ``F · M · fold(offset)`` and the frames right below it get
    ``M⁻¹`` in front, with ``M`` the least motion taking ``start_line`` onto the joint's line
    (the identity without ``start_line``), whose axis and pivot the joint then takes.

    Returns:
        ``{"folded": True, "origin_moved_mm", "origin_turned_deg"}``, or ``{"folded": False,
        "reason"}`` when the joint is not a lone hinge or slide of its body, or a mimic joint
        follows it.
    """
    module = model.joint(joint)
    line = _single_line(module)
    reference = line if start_line is None else start_line
    frame = next(f for f in model.frame_names if joint in model.frame_joint_names(f))
    if line is None or line.kind != reference.kind:
        return {"folded": False, "reason": "not a hinge or a slide: the offset stays in the map"}
    if model.frame_joint_names(frame) != [joint] or model.mimic_of(joint) is not None:
        return {"folded": False, "reason": "its body has other joints: the offset stays in the map"}
    if any((model.mimic_of(other) or ("",))[0] == joint for other in model.joints()):
        return {"folded": False, "reason": "a mimic joint follows it: the offset stays in the map"}
    a0, p0 = np.asarray(reference.axis), np.asarray(reference.point)
    a, p = np.asarray(line.axis), np.asarray(line.point)
    motion = homogeneous(rotation_between(a0, a), np.zeros(3))
    if line.kind == ROTATION:  # also the shift taking the file's pivot onto the line
        p = p + a * float((p0 - p) @ a)  # the identified line's point nearest the pivot
        motion[:3, 3] = p - motion[:3, :3] @ p0
        fold = rotation_about_line(a0, p0, offset)
    else:  # a slide: only its direction matters
        fold = homogeneous(np.eye(3), a0 * offset)
    index = model.frame_names.index(frame)
    transform = model.frame_transforms[index]
    with torch.no_grad():
        inverse = np.linalg.inv(motion)
        for child, parent in enumerate(model._parents):
            if parent == index:
                below = model.frame_transforms[child]
                below.set_matrix(inverse @ below.matrix())
        origin = transform.matrix()
        transform.set_matrix(origin @ motion @ fold)
        module.set_line(0, a0, p0)
    change = np.linalg.inv(origin) @ transform.matrix()
    return {
        "folded": True,
        "origin_moved_mm": float(1e3 * np.linalg.norm(change[:3, 3])),
        "origin_turned_deg": float(
            np.degrees(np.linalg.norm(rotation_vectors(change[None, :3, :3])[0]))
        ),
    }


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
