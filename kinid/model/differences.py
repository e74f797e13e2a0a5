"""How one model differs from another with the same frames: a calibration as a diff.

:func:`model_differences` compares, frame by frame, the fixed transforms (a URDF joint's
``<origin>``, an MJCF body's ``pos``/``quat``) and, joint by joint, the axes and points of the
joints' lines, between a model and the model it was identified from. ``kinid show --diff``
prints it.
"""

from __future__ import annotations

import math

import numpy as np

from kinid.geometry import np_matrix_to_quat
from kinid.model.kinematic_model import TRACKER, KinematicModel

__all__ = ["TOLERANCE_MM", "TOLERANCE_DEG", "model_differences"]

TOLERANCE_MM = 1e-6
TOLERANCE_DEG = 1e-6
"""Changes below these are left out (rounding in the files)."""


def _angle_deg(rotation: np.ndarray) -> float:
    quat = np_matrix_to_quat(rotation)
    return math.degrees(2.0 * math.atan2(float(np.linalg.norm(quat[1:])), abs(float(quat[0]))))


def model_differences(model: KinematicModel, start: KinematicModel) -> list[dict]:
    """The changes from ``start`` to ``model``, in ``model``'s frame order.

    Returns:
        One entry per changed frame transform (``{"frame", "kind": "origin", "moved_mm",
        "turned_deg", "xyz_mm": change in the parent's axes}``) and per changed joint line
        (``{"frame", "kind": "joint", "joint", "line", "axis_turned_deg", "point_moved_mm"}``).
        Frames or joints only one model has are ``{"frame", "kind": "only in ..."}``.
    """
    out: list[dict] = []
    start_index = {n: i for i, n in enumerate(start.frame_names)}
    for index, name in enumerate(model.frame_names):
        if model.frame_kind(name) == TRACKER:
            continue
        if name not in start_index:
            out.append({"frame": name, "kind": "only in the identified model"})
            continue
        before = start.frame_transforms[start_index[name]].matrix()
        after = model.frame_transforms[index].matrix()
        moved = 1e3 * (after[:3, 3] - before[:3, 3])
        turned = _angle_deg(before[:3, :3].T @ after[:3, :3])
        if np.linalg.norm(moved) > TOLERANCE_MM or turned > TOLERANCE_DEG:
            out.append(
                {
                    "frame": name,
                    "kind": "origin",
                    "moved_mm": float(np.linalg.norm(moved)),
                    "turned_deg": turned,
                    "xyz_mm": moved.tolist(),
                }
            )
        start_joints = set(start.frame_joint_names(name))
        for joint in model.frame_joint_names(name):
            if joint not in start_joints:
                out.append({"frame": name, "kind": "only in the identified model", "joint": joint})
                continue
            for k, (line, old) in enumerate(
                zip(model.joint(joint).lines(), start.joint(joint).lines(), strict=False)
            ):
                axis_deg = 0.0
                if line.axis is not None and old.axis is not None:
                    cos = float(np.clip(np.dot(line.axis, old.axis), -1.0, 1.0))
                    axis_deg = math.degrees(math.acos(cos))
                point_mm = 1e3 * float(np.linalg.norm(np.asarray(line.point) - old.point))
                if axis_deg > TOLERANCE_DEG or point_mm > TOLERANCE_MM:
                    out.append(
                        {
                            "frame": name,
                            "kind": "joint",
                            "joint": joint,
                            "line": k,
                            "axis_turned_deg": axis_deg,
                            "point_moved_mm": point_mm,
                        }
                    )
    for name in start.frame_names:
        if start.frame_kind(name) != TRACKER and name not in model.frame_names:
            out.append({"frame": name, "kind": "only in the start model"})
    return out
