"""The analytic start of an identification run: functional joint lines and tracker offsets.

:func:`functional_start` is the ``initial guess`` stage's choice of the starting geometry
(:class:`kinid.identify.config.IdentifyConfig` ``init``): hinges between tracked bodies are put on
the functional axes and pivots of the data (:mod:`kinid.identify.start.functional`), tracker offsets
are set from a reference frame. A segment measured by markers as points takes part through the
rigid fit of its markers' layout (:mod:`kinid.identify.start.tracked`): its markers are placed
on it from the layout.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.errors import ConfigError, DataError
from kinid.identify.start.functional import (
    hinge_axis,
    pivot_point,
    relative_poses,
    rotation_between,
    rotation_vectors,
)
from kinid.identify.start.tracked import Tracked, tracked_units, unit_parents
from kinid.model.joint_type import ROTATION, JointLine

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["DOMINANT_PLANARITY", "functional_start"]

DOMINANT_PLANARITY = 0.8
"""Share of the relative rotation one hinge of several must carry to start on the data's axis."""


def functional_start(
    run: IdentifyRun,
    choices: dict[str, tuple[int, float]] | None = None,
    angles: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
    only: set[str] | None = None,
) -> dict:
    """An analytic start from the data: functional joint lines and tracker offsets.

    Tracked bodies, and segments with at least 3 marker points (the rigid fit of their
    layout, :class:`kinid.identify.start.tracked.Tracked`), are visited parent first. For each
    below a tracked parent:

    - when every DOF between them turns about a line of its joint (hinges, the axes of a
      universal joint: :meth:`kinid.JointType.lines`) and there is one such line, or one carries
      most of their relative rotation (planarity ≥ :data:`DOMINANT_PLANARITY`, a knee's
      flexion), that line is put on the functional axis and pivot of their relative motion
      (:mod:`kinid.identify.start.functional`). Below the anchor this is done by choosing the
      anchor's tracker offset (a gauge of the whole chain), further down by setting the line
      itself (:meth:`kinid.JointType.set_line`);
    - the body's tracker offset (a marker segment: every marker's point, from the layout) is set
      so that the model reproduces the data at a reference frame (the frame of median angle for
      a hinge, else the most central relative pose) with the model's reference coordinates; for
      a hinge, at the angle that puts the middle of the observed motion on the middle of the
      joint's range (:func:`_reference_angle`).

    Other joints keep the model file's geometry. With ``init="auto"`` this
    runs for every anchored chain; ``init="file"`` keeps the file's geometry and body-frame
    trackers.

    Args:
        run: The run (its model and trackers are set in place).
        choices: Per tracked child body (or marker segment) of a pair with several hinge lines,
            ``(line, sense)``:
            put the functional axis on that line of the pair's list (``pairs[child]["hinges"]``
            of the result) even when it is not dominant, with the data's axis as found
            (``sense`` +1) or reversed (-1). The exploration stage
            (:mod:`kinid.identify.start.explore`) starts from these.
        angles: Filled, when given, with ``column → (frames, q)``: the placed hinge's angle in
            each usable training frame (the functional angle about its axis, in the joint's
            coordinate), a start for per-frame IK.
        only: Tracked child bodies (or marker segments) whose pairs are placed (None: every
            pair); the others keep their geometry and trackers.

    Returns:
        ``{"method": "file"}``, or ``{"method": "functional", "pairs": {...}}`` with the
        diagnostics of each pair (joint placed, axis planarity, pivot RMS; ``hinges``, the
        pair's hinge lines, where it has several).

    Raises:
        ConfigError: ``--init functional`` on a chain without a tracked root segment.
    """
    config, chain = run.config, run.chain
    if config.init == "file" or (config.init == "auto" and chain.anchor is None):
        return {"method": "file"}
    if chain.anchor is None:
        raise ConfigError(
            "--init functional needs a tracked root segment to start from; tracked: "
            + ", ".join(chain.bodies)
        )
    units = tracked_units(run)
    parents = unit_parents(run, units)
    top = next(i for i, unit in enumerate(units) if unit.name == chain.anchor_name)
    order, pending = [top], [top]
    while pending:
        above = pending.pop(0)
        below = [i for i, p in enumerate(parents) if p == above]
        order.extend(below)
        pending.extend(below)
    pairs = {}
    for child in order[1:]:
        name = units[child].name
        if only is not None and name not in only:
            continue
        if not (units[child].placeable(run) and units[parents[child]].placeable(run)):
            pairs[name] = {
                "parent": units[parents[child]].name,
                "note": "no 3 markers of a segment seen together: file geometry",
            }
            continue
        choice = (choices or {}).get(name)
        pairs[name] = _start_pair(
            run, units[parents[child]], units[child], parents[child] == top, choice, angles
        )
    return {"method": "functional", "pairs": pairs}


def _start_pair(
    run: IdentifyRun,
    parent: Tracked,
    child: Tracked,
    anchored: bool,
    choice: tuple[int, float] | None = None,
    angles: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
) -> dict:
    """Functional start of one tracked pair (see :func:`functional_start`).

    ``anchored``: the parent is the chain's anchor.
    """
    model = run.model
    parent_name, child_name = parent.name, child.name
    frames = run.dataset.train_frames
    relative = relative_poses(parent.poses(run)[frames], child.poses(run)[frames])
    path, frame = [], child_name
    while frame is not None and frame != parent_name:
        path.append(frame)
        frame = model.parent(frame)
    path.reverse()  # frames below the parent, down to the child
    moving = [(f, j) for f in path for j in model.frame_joint_names(f) if model.joint(j).ndof]
    info: dict = {"parent": parent_name}
    usable = np.isfinite(relative).all(axis=(1, 2))
    rel = relative[usable]
    if len(rel) < 10:
        info["note"] = "fewer than 10 frames with both bodies measured: file geometry"
        return info
    axis_a = None
    hinges = [(f, j, k) for f, j in moving for k in _turning_lines(model.joint(j))]
    if len(hinges) > 1:
        info["hinges"] = [f"{j}" if model.joint(j).ndof == 1 else f"{j}[{k}]" for _, j, k in hinges]
    if hinges and len(hinges) == sum(model.joint(j).ndof for _, j in moving):
        try:
            axis_a, _, planarity = hinge_axis(relative)
            pivot_a, _, pivot_rms = pivot_point(relative)
        except DataError as exc:
            info["note"] = f"no functional axis ({exc}): file geometry"
        else:
            if choice is not None:  # an exploration start: this line, this sense
                chosen = hinges[choice[0]]
                info.update(joint=chosen[1], axis_planarity=planarity, pivot_rms_mm=pivot_rms)
                info["choice"] = {"line": choice[0], "sense": choice[1]}
            elif len(hinges) > 1 and planarity < DOMINANT_PLANARITY:
                info["note"] = (
                    f"{len(hinges)} hinge lines and no dominant one (planarity {planarity:.2f}): "
                    "file geometry"
                )
                axis_a = None
            else:  # one hinge, or one that carries most of the motion (a knee's flexion)
                chosen = _closest_hinge(model, parent_name, hinges, axis_a)
                info.update(joint=chosen[1], axis_planarity=planarity, pivot_rms_mm=pivot_rms)
            if axis_a is not None and len(hinges) > 1:
                info["line"] = hinges.index(chosen)
    with torch.no_grad():
        q0 = model.qpos0()
        zeros = torch.zeros(model.n_dof, dtype=torch.float64)
        if axis_a is not None:
            owner, joint, k = chosen
            module = model.joint(joint)
            line = module.lines()[k]
            if module.ndof > 1:
                info["dof"] = line.dof  # which of the joint's coordinates reference_angle_deg sets
            at_zero = model(zeros, frames=[parent_name])[parent_name].cpu().double().numpy()
            joint_pose = model.joint_frame_poses(zeros)[joint].cpu().double().numpy()
            in_parent = np.linalg.inv(at_zero) @ joint_pose  # joint frame in the parent body
            axis_m = in_parent[:3, :3] @ line.axis
            point_m = in_parent[:3, :3] @ line.point + in_parent[:3, 3]
            if float(axis_a @ axis_m) < 0:  # the data fix the line, not its sense
                axis_a = -axis_a
            if choice is not None and choice[1] < 0:
                axis_a = -axis_a
            if anchored:  # move the whole chain: the anchor's offset is a gauge
                rotation = rotation_between(axis_m, axis_a)
                measured_from_body = np.eye(4)
                measured_from_body[:3, :3] = rotation
                measured_from_body[:3, 3] = pivot_a - rotation @ point_m
                parent.set_offset(run, np.linalg.inv(measured_from_body))
            else:  # put the hinge itself on the line, given the parent's tracker
                offset = parent.offset(run)  # measured frame in the parent body
                axis_p = offset[:3, :3] @ axis_a
                pivot_p = offset[:3, :3] @ pivot_a + offset[:3, 3]
                to_joint = np.linalg.inv(in_parent)
                axis_new = to_joint[:3, :3] @ axis_p
                point_new = to_joint[:3, :3] @ pivot_p + to_joint[:3, 3]
                module.set_line(k, axis_new, point_new)
            reference, q_reference, offsets = _reference_angle(rel, axis_a, model, joint, line.dof)
            column = model.joint_columns(joint)[line.dof]
            q0 = q0.clone()
            q0[column] = q_reference
            info["reference_angle_deg"] = math.degrees(q_reference)
            if angles is not None:
                angles[column] = (frames[usable], q_reference + offsets)
        else:
            reference = _central_frame(rel)
        body_names = [parent_name, child_name]
        at_q0 = {n: p.cpu().double().numpy() for n, p in model(q0, frames=body_names).items()}
        to_child = np.linalg.inv(at_q0[child_name]) @ at_q0[parent_name]
        child.set_offset(run, to_child @ parent.offset(run) @ rel[reference])
        if child.markers and axis_a is not None:
            _fit_markers(run, parent, child, frames[usable], q0, column, q_reference + offsets)
    return info


def _fit_markers(
    run: IdentifyRun,
    parent: Tracked,
    child: Tracked,
    frames: np.ndarray,
    q0: torch.Tensor,
    column: int,
    q: np.ndarray,
) -> None:
    """Place a marker segment's markers from every frame of the pair, at its hinge angles ``q``.

    The segment's pose in each frame is the parent's measured pose carried down by the start
    model at that frame's angle (:meth:`kinid.identify.start.tracked.Tracked.fit_markers`).
    """
    model = run.model
    angles = q0.detach().cpu().double().repeat(len(frames), 1)
    angles[:, column] = torch.as_tensor(q, dtype=torch.float64)
    at = model(angles, frames=[parent.name, child.name])
    parent_world, child_world = (at[n].cpu().double().numpy() for n in (parent.name, child.name))
    measured = parent.poses(run)[frames] @ np.linalg.inv(parent.offset(run))  # parent body
    child.fit_markers(run, frames, measured @ np.linalg.inv(parent_world) @ child_world)


def _turning_lines(joint) -> list[int]:
    """Indices of the lines of ``joint`` that one of its DOF turns about (hinge lines)."""
    return [k for k, line in enumerate(joint.lines()) if _turns(line)]


def _turns(line: JointLine) -> bool:
    return line.axis is not None and line.kind == ROTATION and line.dof is not None


def _closest_hinge(model, parent: str, hinges: list[tuple[str, str, int]], axis: np.ndarray):
    """The hinge line whose axis (in the parent body, at zero angles) is closest to ``axis``."""
    with torch.no_grad():
        zeros = torch.zeros(model.n_dof, dtype=torch.float64)
        at_zero = model(zeros, frames=[parent])[parent].cpu().double().numpy()
        poses = model.joint_frame_poses(zeros)
    best, best_cos = hinges[0], -1.0
    for owner, joint, k in hinges:
        rot = np.linalg.inv(at_zero)[:3, :3] @ poses[joint].cpu().double().numpy()[:3, :3]
        cos = abs(float(axis @ (rot @ model.joint(joint).lines()[k].axis)))
        if cos > best_cos:
            best, best_cos = (owner, joint, k), cos
    return best


def _reference_angle(
    rel: np.ndarray, axis: np.ndarray, model, joint: str, dof: int
) -> tuple[int, float, np.ndarray]:
    """The frame of median angle about ``axis`` and the angle to give the joint's DOF ``dof``.

    Also every frame's angle about ``axis`` relative to that frame. The data's angles are known
    up to an offset. It is chosen so that the middle of the observed range of motion falls on
    the middle of the DOF's range in the model (its reference position when unlimited): a knee
    that flexes 0-110° in the data starts as one that flexes within the model's 0-120°, not
    shifted by half its range. With several joints between the two bodies that offset is not a
    gauge: the other joints' axes sit at the model's angles.
    """
    reference = rel[len(rel) // 2, :3, :3]
    angle = rotation_vectors(rel[:, :3, :3] @ reference.T) @ axis
    median = int(np.argsort(angle)[len(angle) // 2])
    relative = angle - angle[median]  # angles with the median frame at 0
    column = model.joint_columns(joint)[dof]
    centre = float(model.qpos0()[column])
    limits = model.joint(joint).dof_limits()[dof]
    if limits is not None and all(math.isfinite(v) for v in limits):
        centre = 0.5 * (limits[0] + limits[1])
    observed_centre = 0.5 * (float(relative.max()) + float(relative.min()))
    return median, centre - observed_centre, relative


def _central_frame(rel: np.ndarray) -> int:
    """Index of the relative pose closest (in rotation) to the mean of all of them."""
    reference = rel[len(rel) // 2, :3, :3]
    vectors = rotation_vectors(rel[:, :3, :3] @ reference.T)
    return int(np.argmin(np.linalg.norm(vectors - vectors.mean(0), axis=1)))
