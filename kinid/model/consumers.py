"""The real consumers of model files, run on them: MuJoCo compiles MJCF, yourdfpy reads URDF.

Every export is checked before it replaces its target (:func:`check_mjcf_export`,
:func:`check_urdf_export`): first kinid reads it back with its own reader and compares FK over
random configurations of every DOF (:func:`kinid.model.export_checks.reread_fk_error`), then
MuJoCo or yourdfpy does, as here. The corpus tests use the consumers' comparisons on files
other people wrote (:func:`mujoco_fk_error`, :func:`urdf_fk_error`).

Frames are matched by the name kinid gives them when it reads the file (so a site named like a
body is ``site:<name>``, an unnamed body ``body_<id>``); joints by the same rule. The joint
coordinates of hinge, slide, ball and mimic joints are given to MuJoCo as kinid reads them (a ball
joint's rotation vector becomes MuJoCo's quaternion); free joints stay at the file's pose (kinid's
FK without root poses); joints of plugin types stay at their ``qpos0`` on both sides (kinid's
own reading of the file, checked first, moves them too).
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path

import numpy as np
import torch

from kinid.errors import ExportError, KinidError
from kinid.model.export_checks import configurations, reread_fk_error

__all__ = [
    "mujoco_fk_error",
    "urdf_fk_error",
    "check_mjcf_export",
    "check_urdf_export",
    "compile_quietly",
    "load_urdf",
    "CHECK_TOL",
]

CHECK_TOL = 1e-9
"""Largest FK difference (metres, rotation-matrix entries) an export may show against kinid."""
_MJ_TYPES = {"revolute", "prismatic", "ball", "free", "fixed"}


def compile_quietly(path: Path):
    """``mujoco.MjModel.from_xml_path`` with MuJoCo's warnings kept out of ``MUJOCO_LOG.TXT``.

    MuJoCo writes its warnings (deprecated attributes of a user's file...) to a log file in the
    working directory; a check of kinid's has no business leaving one there.

    Raises:
        ValueError: MuJoCo refuses the file (its message).
    """
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    finally:
        mujoco.set_mju_user_warning(previous)


def _compile(path: Path):
    try:
        return compile_quietly(path)
    except Exception as exc:  # mujoco raises ValueError with its own message
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise ExportError(f"MuJoCo does not compile it: {text}") from None


def _rotvec_quat(r: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(r))
    if angle < 1e-300:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * r / angle])


def _with_fixed_plugin_joints(model, q: torch.Tensor) -> torch.Tensor:
    """``q`` with the columns of plugin-type joints set to their ``qpos0``."""
    q = q.clone()
    qpos0 = model.qpos0().to(q.dtype)
    for name, joint in model.joints().items():
        if joint.type_name not in _MJ_TYPES:
            columns = list(model.joint_columns(name))
            q[:, columns] = qpos0[columns]
    return q


def _rows(q, model) -> torch.Tensor:
    q = torch.as_tensor(q, dtype=torch.float64)
    return q.reshape(q.shape[0] if q.ndim == 2 else 1, model.n_dof)


def _poses(model, q: torch.Tensor) -> dict[str, np.ndarray]:
    with torch.no_grad():
        return {k: v.double().cpu().numpy() for k, v in model.forward(q).items()}


def mujoco_fk_error(path: str | Path, model, q: torch.Tensor) -> float:
    """Largest difference between MuJoCo's ``mj_kinematics`` of ``path`` and ``model``'s FK.

    Args:
        path: An MJCF file.
        model: A :class:`kinid.KinematicModel` whose frame and joint names are those kinid
            reads from ``path``.
        q: ``(m, n_dof)`` configurations of ``model``.

    Raises:
        ExportError: MuJoCo does not compile the file, or a frame of ``model`` is not in it.
    """
    import mujoco

    from kinid.model.formats.mjcf_reader import MJCF_ID, read_mjcf

    path = Path(path)
    mj = _compile(path)
    spec = read_mjcf(path)
    data = mujoco.MjData(mj)
    q = _with_fixed_plugin_joints(model, _rows(q, model))
    ours = _poses(model, q)
    frames = {f.name: f for f in spec.frames}
    missing = [n for n in model.frame_names if n not in frames and n != "world"]
    if missing:
        raise ExportError(f"frames {', '.join(missing[:5])} are not in the file")
    joints = [joint for _frame, joint in spec.joints()]
    if len(joints) != mj.njnt:
        raise ExportError(f"kinid reads {len(joints)} joints, MuJoCo {mj.njnt}")
    worst = 0.0
    for row in range(q.shape[0]):
        data.qpos[:] = _qpos(mj, model, joints, q[row].numpy())
        mujoco.mj_kinematics(mj, data)
        for name, frame in frames.items():
            if name not in ours:
                continue
            index = frame.attrs[MJCF_ID]
            if frame.kind == "site":
                pos, rot = data.site_xpos[index], data.site_xmat[index]
            else:
                pos, rot = data.xpos[index], data.xmat[index]
            pose = ours[name][row]
            worst = max(
                worst,
                float(np.abs(pose[:3, 3] - pos).max()),
                float(np.abs(pose[:3, :3] - rot.reshape(3, 3)).max()),
            )
    return worst


def _qpos(mj, model, joints: list, q: np.ndarray) -> np.ndarray:
    import mujoco

    qpos = mj.qpos0.copy()
    known = model.joints()
    for index, joint in enumerate(joints):
        adr, kind = mj.jnt_qposadr[index], mj.jnt_type[index]
        if joint.name not in known or kind == mujoco.mjtJoint.mjJNT_FREE:
            continue
        mimic = model.mimic_of(joint.name)
        columns = list(model.joint_columns(joint.name))
        if kind == mujoco.mjtJoint.mjJNT_BALL:
            qpos[adr : adr + 4] = _rotvec_quat(q[columns])
        elif mimic is not None:
            leader, gain, offset = mimic
            qpos[adr] = gain * q[model.joint_columns(leader)[0]] + offset
        elif len(columns) == 1:
            qpos[adr] = q[columns[0]]
    return qpos


def load_urdf(path: str | Path):
    """Yourdfpy's reading of a URDF (scene graph, no meshes), its log kept quiet.

    Raises:
        ExportError: yourdfpy does not read it (its message).
    """
    import yourdfpy

    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        return yourdfpy.URDF.load(
            str(path),
            build_scene_graph=True,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises many kinds
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise ExportError(f"yourdfpy does not read it: {text}") from None


def urdf_fk_error(path: str | Path, model, q: torch.Tensor, base: str | None = None) -> float:
    """Largest difference between yourdfpy's link poses of ``path`` and ``model``'s FK.

    Poses are relative to the URDF's root link, which is kinid's world for a URDF, or the
    model's frame ``base`` (a floating body written as the root link).

    Raises:
        ExportError: yourdfpy does not read the file, or a frame of ``model`` is not a link.
    """
    path = Path(path)
    urdf = load_urdf(path)
    q = _with_fixed_plugin_joints(model, _rows(q, model))
    ours = _poses(model, q)
    if base is not None:
        inverse = np.linalg.inv(ours[base])  # (m, 4, 4)
        ours = {n: inverse @ p for n, p in ours.items()}
    names = model.frame_names if base is None else [n for n in ours if n in urdf.link_map]
    missing = [n for n in names if n not in urdf.link_map and n != "world"]
    if missing:
        raise ExportError(f"frames {', '.join(missing[:5])} are not links of the file")
    actuated = set(urdf.actuated_joint_names)
    worst = 0.0
    for row in range(q.shape[0]):
        cfg = {}
        for column, name in enumerate(model.joint_names):
            if name in actuated:
                cfg[name] = float(q[row, column])
        urdf.update_cfg(cfg)
        for name in names:
            if name in urdf.link_map:
                theirs = urdf.get_transform(name, urdf.base_link)
                worst = max(worst, float(np.abs(ours[name][row] - theirs).max()))
    return worst


def _measured(kind: str, measure):
    """``measure()``; a reader's error (kinid cannot read the file back) as an ExportError."""
    try:
        return measure()
    except ExportError:
        raise
    except KinidError as exc:
        raise ExportError(f"kinid cannot read back its {kind} export: {exc}") from None


def _check(kind: str, path: Path, model, error, base: str | None = None) -> None:
    if model.dtype != torch.float64:  # the file holds its numbers in full: compare in float64
        model = copy.deepcopy(model).to(torch.float64)
    q = configurations(model)
    worst, frame = _measured(kind, lambda: reread_fk_error(path, model, kind, q, base=base))
    if not worst <= CHECK_TOL:  # kinid's own reading first: it moves every DOF
        raise ExportError(
            f"kinid reads its {kind} export back with other forward kinematics: "
            f"{model.frame_kind(frame)} {frame!r} is off by {worst:.3g} (the largest difference, "
            f"over {q.shape[0]} configurations of every DOF; tolerance {CHECK_TOL:g})"
        )
    worst = _measured(kind, lambda: error(path, model, q))
    if not worst <= CHECK_TOL:
        raise ExportError(
            f"the {kind} export's forward kinematics differ from the model's by {worst:.3g} "
            f"(tolerance {CHECK_TOL:g})"
        )


def check_mjcf_export(path: str | Path, model) -> None:
    """Read an exported MJCF with kinid, then compile it with MuJoCo; compare their FK.

    Raises:
        ExportError: kinid reads it back otherwise (names the frame with the largest
            difference and its size) or MuJoCo refuses the file (its message), or the FK differ
            by more than :data:`CHECK_TOL` at ``qpos0`` or at a few configurations inside the
            limits.
    """
    _check("MJCF", Path(path), model, mujoco_fk_error)


def check_urdf_export(path: str | Path, model, base: str | None = None) -> None:
    """Read an exported URDF with kinid, then yourdfpy; compare their poses with ``model``'s FK.

    Args:
        path: The URDF.
        model: The model it was written from.
        base: The model's frame that is the file's root link, when not the world.

    Raises:
        ExportError: kinid reads it back otherwise (names the frame with the largest
            difference and its size), yourdfpy refuses the file, or the FK differ by more than
            :data:`CHECK_TOL`.
    """
    _check("URDF", Path(path), model, lambda p, m, q: urdf_fk_error(p, m, q, base=base), base)
