"""Joint geometry in the measured frames: the gauge-free part of an identified model.

For each joint, its lines (:meth:`kinid.JointType.lines`: an axis and a point per line, a
centre without axis for a ball) are expressed in the measured frame of the nearest tracked body
above it (``parent_frame``) and in that of the tracked body below it (``child_frame``: the only
tracked body the subtree under the joint reaches first; None when there are several or none),
with every joint at ``q = 0`` (or the coordinates given: a calibration's raw zero). The
reported point of a line whose point may slide (a hinge's) or
that only gives a direction (a slide's) is the point of the line closest to the child frame's
origin (the parent frame's when there is no child), so it does not depend on where along the
axis the parametrisation keeps its point; a point the motion fixes (the centre of intersecting
axes, of a ball) is reported as it is, and a point that is a gauge in the plane
(:attr:`kinid.JointLine.point_gauge` ``"plane"``: a planar joint's rotation point) is None. A
joint without lines reports the origin of the frame it acts in. ``line_kinds``,
``point_gauges`` and ``direction_gauges`` give each line's kind (``rotation``, ``translation``,
None for a centre), point gauge and whether its direction is a gauge
(:attr:`kinid.JointLine.direction_gauge`; a translation's point is then None too).

``axes_in_<side>``/``points_in_<side>`` list every line, in the joint's order (the first acts
nearest the parent); ``axis_in_<side>``/``point_in_<side>`` are the first line's, which is all a
one-DOF joint has.
"""

from __future__ import annotations

import numpy as np
import torch

from kinid.model.joint_type import POINT_ALONG_AXIS, POINT_FIXED, POINT_IN_PLANE, TRANSLATION
from kinid.model.kinematic_model import KinematicModel
from kinid.model.tree import tracked_above, tracked_below

__all__ = ["joint_geometry", "WORLD"]

WORLD = "world"
"""``parent_frame`` of a joint with no tracked body above it (the data's world frame)."""


def _line_point(axis: np.ndarray, point: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The point of the line (``point``, ``axis``) closest to ``reference``."""
    return point + axis * float(np.dot(reference - point, axis))


def _moving_joints_between(
    model: KinematicModel, body: str, joint: str, parent: str | None, child: str | None
) -> tuple[int | None, int | None]:
    """Moving joints between ``joint`` and its parent / child frame (None without that frame).

    Zero on a side means the entry on that side is free of the other joints' gauges.
    """

    def moving(frame: str) -> list[str]:
        return [j for j in model.frame_joint_names(frame) if model.joint(j).ndof]

    own = moving(body)
    position = own.index(joint)
    to_parent = None
    if parent is not None:
        to_parent, frame = position, model.parent(body)
        while frame is not None and frame != parent:
            to_parent += len(moving(frame))
            frame = model.parent(frame)
    to_child = None
    if child is not None:
        to_child, frame = len(own) - position - 1, child
        while frame is not None and frame != body:
            to_child += len(moving(frame))
            frame = model.parent(frame)
    return to_parent, to_child


def _local_lines(module) -> list[tuple[np.ndarray | None, np.ndarray, str, str | None, bool]]:
    """``(axis or None, point, point gauge, kind, direction gauge)`` per line, in its frame.

    The point gauge is :attr:`kinid.JointLine.point_gauge`, ``"line"`` for every translation
    (its motion does not depend on the point) and ``"plane"`` for a translation whose direction
    is a gauge (:attr:`kinid.JointLine.direction_gauge`). A joint without lines gives the origin
    of its frame.
    """
    lines = module.lines()
    if not lines:
        return [(None, np.zeros(3), POINT_FIXED, None, False)]
    out = []
    for line in lines:
        gauge = line.point_gauge
        if line.axis is not None and line.kind == TRANSLATION:
            if line.direction_gauge:
                gauge = POINT_IN_PLANE
            elif gauge == POINT_FIXED:
                gauge = POINT_ALONG_AXIS
        out.append((line.axis, line.point, gauge, line.kind, line.direction_gauge))
    return out


def joint_geometry(
    model: KinematicModel,
    tracked: dict[str, str],
    world_from_model: np.ndarray | None = None,
    q: torch.Tensor | None = None,
) -> dict[str, dict]:
    """Every moving joint's axis and point in the measured frames around it.

    Args:
        model: The model (with tracker frames).
        tracked: Tracked body name → the frame whose poses the data gives (its tracker frame,
            or the body itself when its frame is the measured one).
        world_from_model: ``(4, 4)`` data world ← model world, used for joints whose parent frame
            is the world; identity when None.
        q: ``(n_dof,)`` coordinates to express the lines at; zeros when None. With joint
            readings, the calibrated zero (every read coordinate at its reading 0,
            :meth:`kinid.identify.readings.JointReadings.raw_zero`).

    Returns:
        Joint name → ``{"type", "joints_to_parent", "joints_to_child", "parent_frame",
        "axis_in_parent", "point_in_parent", "axes_in_parent", "points_in_parent",
        "child_frame", "axis_in_child", ...}`` (lists of floats; an axis is None for a line
        without an axis, the child entries None without a child frame).
    """
    with torch.no_grad():
        if q is None:
            q = torch.zeros(model.n_dof, dtype=torch.float64)
        joint_frames = {n: p.cpu().double().numpy() for n, p in model.joint_frame_poses(q).items()}
        wanted = sorted(set(tracked.values()))
        world = {n: p.cpu().double().numpy() for n, p in model(q, frames=wanted).items()}
    registration = np.eye(4) if world_from_model is None else np.asarray(world_from_model)
    out: dict[str, dict] = {}
    for body in model.frame_names:
        for name in model.frame_joint_names(body):
            module = model.joint(name)
            if module.floating or module.ndof == 0:
                continue
            pose = joint_frames[name]
            parent = tracked_above(model, body, tracked)
            below = tracked_below(model, body, tracked)
            child = below[0] if len(below) == 1 else None
            frames = {}
            if parent is None:
                frames["parent"] = (WORLD, registration)  # model world → data world
            else:
                frames["parent"] = (parent, np.linalg.inv(world[tracked[parent]]))
            if child is not None:
                frames["child"] = (child, np.linalg.inv(world[tracked[child]]))
            reference = None
            if child is not None:
                reference = world[tracked[child]][:3, 3]
            elif parent is not None:
                reference = world[tracked[parent]][:3, 3]
            lines_w = []  # (axis, point or None) per line, in the model's world
            local = _local_lines(module)
            for axis_local, point_local, gauge, *_ in local:
                axis_w = None if axis_local is None else pose[:3, :3] @ axis_local
                point_w = pose[:3, :3] @ point_local + pose[:3, 3]
                if gauge == POINT_ALONG_AXIS and reference is not None:
                    point_w = _line_point(axis_w, point_w, reference)
                lines_w.append((axis_w, None if gauge == POINT_IN_PLANE else point_w))
            entry: dict = {"type": module.type_name}
            entry["line_kinds"] = [line[3] for line in local]
            entry["point_gauges"] = [line[2] for line in local]
            entry["direction_gauges"] = [line[4] for line in local]
            between = _moving_joints_between(model, body, name, parent, child)
            entry["joints_to_parent"], entry["joints_to_child"] = between
            for side in ("parent", "child"):
                if side not in frames:
                    entry.update({f"{side}_frame": None, f"axis_in_{side}": None})
                    entry.update({f"point_in_{side}": None, f"axes_in_{side}": None})
                    entry[f"points_in_{side}"] = None
                    continue
                frame_name, inverse = frames[side]
                axes = [None if a is None else (inverse[:3, :3] @ a).tolist() for a, _ in lines_w]
                points = [
                    None if p is None else (inverse[:3, :3] @ p + inverse[:3, 3]).tolist()
                    for _, p in lines_w
                ]
                entry[f"{side}_frame"] = frame_name
                entry[f"axis_in_{side}"], entry[f"point_in_{side}"] = axes[0], points[0]
                entry[f"axes_in_{side}"], entry[f"points_in_{side}"] = axes, points
            out[name] = entry
    return out
