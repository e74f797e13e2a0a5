"""MJCF writer: the current geometry of a :class:`kinid.KinematicModel` as a MuJoCo file.

The XML is written here with :func:`kinid.formatting.fmt_vec` (full float64 precision; MuJoCo's own
``MjSpec.to_xml()`` keeps about six significant digits). Rules:

- ``<compiler angle="radian"/>``; frames become ``<body name pos quat>`` nested under
  ``<worldbody>``, parentless frames directly in it. A URDF root link is such a body, at the
  identity; a joint-free parentless frame named ``world`` (a URDF ``world`` link) is not written,
  as MuJoCo reserves that name for its world body: its pose is composed into its children's.
- Joints come from each joint plugin's :meth:`~kinid.model.joint_type.JointType.to_mjcf`; the MJCF
  attributes the MJCF reader kept in ``JointSpec.attrs`` (damping, armature...; keys without ``:``,
  so not the URDF reader's ``urdf:...``) and ``FrameSpec.attrs["mjcf_body"]`` are written back.
- A body with a free joint must be a top-level body in MuJoCo: when its ancestors are joint-free
  it is written directly in ``<worldbody>`` at its composed world pose.
- ``site`` and ``tracker`` frames without joints become ``<site>`` elements of the nearest body
  above them; frames attached to a site hang off that body, their pose composed through the site.
- A mimic joint ``q1 = m·q2 + o`` becomes ``<equality><joint joint1=q1 joint2=q2
  polycoef="c0 m 0 0 0"/>`` with ``c0 = m·ref2 + o − ref1`` (MuJoCo's
  ``q1 − ref1 = c0 + c1·(q2 − ref2)``).
- Inertials: the one the MJCF reader kept (``FrameSpec.attrs["mjcf_inertial"]``), else the
  link's URDF ``<inertial>`` with its mass as written (an inertia MuJoCo would refuse, zero or
  unbalanced as URDFs often have, is replaced by the nearest one it accepts). A body with joints
  and no mass of its own nor on the joint-free bodies welded to it gets a tiny one
  (``mass="0.001"``), so that kinematic-only models compile; other bodies get none. Geoms kept by
  the MJCF reader (``FrameSpec.attrs["mjcf_geoms"]``) are written back unless they need assets
  (meshes, hfields).

This writer is used for models without an MJCF source (URDF files, models built in memory); a
model read from an MJCF file is exported by editing that file (:mod:`mjcf_patch`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lxml import etree

from kinid.atomic import atomic_write_xml
from kinid.errors import ExportError
from kinid.formatting import fmt_float, fmt_vec
from kinid.geometry import matrix_pos_quat, np_matrix_to_quat, pose_matrix
from kinid.model.export_checks import mjcf_joints
from kinid.model.formats.mjcf_reader import MJCF_BODY, MJCF_GEOMS, MJCF_INERTIAL, MJCF_NAME
from kinid.model.formats.urdf_reader import URDF_ELEMENTS, rpy_to_matrix
from kinid.model.spec import FrameSpec, ModelSpec

__all__ = ["write_mjcf", "mjcf_tree", "MJCF_INERTIAL", "MJCF_GEOMS", "MJCF_BODY"]

_DEFAULT_INERTIAL = {"pos": "0 0 0", "mass": "0.001", "diaginertia": "1e-06 1e-06 1e-06"}
_JOINT_SKIP = ("name", "type", "pos", "axis", "ref", "range", "limited", "class")
_GEOM_SKIP = ("mesh", "hfield", "material", "class", "childclass")
_SITE_KINDS = ("site", "tracker")
_ASSET_GEOMS = ("mesh", "hfield", "sdf")


def _urdf_inertial(frame: FrameSpec) -> dict[str, str] | None:
    """The link's URDF ``<inertial>`` as MJCF attributes, or None when absent or invalid."""
    for text in frame.attrs.get(URDF_ELEMENTS, []) or []:
        element = etree.fromstring(text)
        if element.tag != "inertial":
            continue
        try:
            origin = element.find("origin")
            xyz = (
                np.zeros(3)
                if origin is None
                else np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
            )
            rpy = (
                np.zeros(3)
                if origin is None
                else np.array([float(v) for v in origin.get("rpy", "0 0 0").split()])
            )
            mass = float(element.find("mass").get("value"))
            i = element.find("inertia")
            keys = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
            full = np.array([float(i.get(k, "0")) for k in keys])
        except (AttributeError, TypeError, ValueError):
            return None
        if not (np.isfinite(mass) and mass > 0 and np.all(np.isfinite(full))):
            return None
        tensor = np.array(
            [[full[0], full[3], full[4]], [full[3], full[1], full[5]], [full[4], full[5], full[2]]]
        )
        rot = rpy_to_matrix(rpy)
        body = rot @ tensor @ rot.T  # MJCF's fullinertia is in the body frame, with no quat
        eig = np.linalg.eigvalsh(body)
        if eig[0] > 0 and 2 * eig.max() <= eig.sum() * (1 - 1e-12):
            values = (body[0, 0], body[1, 1], body[2, 2], body[0, 1], body[0, 2], body[1, 2])
            return {"pos": fmt_vec(xyz), "mass": fmt_float(mass), "fullinertia": fmt_vec(values)}
        return {"pos": fmt_vec(xyz), "mass": fmt_float(mass), **_acceptable_inertia(body)}
    return None


def _acceptable_inertia(tensor: np.ndarray) -> dict[str, str]:
    """The nearest inertia MuJoCo accepts (positive, triangle inequality), as quat+diaginertia.

    URDFs often carry zero or unbalanced inertias; the link's mass is kept as written.
    """
    eig, vec = np.linalg.eigh(tensor)
    if np.linalg.det(vec) < 0:
        vec[:, 2] = -vec[:, 2]
    floor = max(float(np.abs(eig).max()) * 1e-6, 1e-12)
    eig = np.maximum(eig, floor)
    eig[2] = min(eig[2], (eig[0] + eig[1]) * (1 - 1e-9))
    eig = np.maximum(eig, floor)
    return {"quat": fmt_vec(np_matrix_to_quat(vec)), "diaginertia": fmt_vec(eig)}


def _needs_asset(geom: dict) -> bool:
    return any(key in geom for key in ("mesh", "hfield")) or geom.get("type") in _ASSET_GEOMS


class _Writer:
    def __init__(self, model) -> None:
        self.model = model
        self.spec: ModelSpec = model.to_spec()
        self.children: dict[str | None, list[FrameSpec]] = {}
        for frame in self.spec.frames:
            self.children.setdefault(frame.parent, []).append(frame)
        self.equalities: list[dict[str, str]] = []
        self.refs = {j.name: j.ref for _f, j in self.spec.joints()}

    def skipped_world(self, frame: FrameSpec) -> bool:
        return frame.parent is None and frame.name == "world" and not frame.joints

    def write(self) -> etree._Element:
        root = etree.Element("mujoco", model=self.spec.name)
        etree.SubElement(root, "compiler", angle="radian")
        world = etree.SubElement(root, "worldbody")
        for frame in self.spec.frames:  # MuJoCo: free bodies are top level, at their world pose
            if self.floating(frame):
                self.place(world, frame, self.fixed_world_pose(frame.parent), top=True)
            elif frame.parent is None:
                self.place(world, frame, np.eye(4), top=True)
        if self.equalities:
            equality = etree.SubElement(root, "equality")
            for attrs in self.equalities:
                etree.SubElement(equality, "joint", attrs)
        return root

    def fixed_world_pose(self, name: str | None) -> np.ndarray:
        """World pose of a frame whose ancestors are all joint-free."""
        pose = np.eye(4)
        while name is not None:
            frame = self.spec.frame(name)
            pose = pose_matrix(frame.pos, frame.quat) @ pose
            name = frame.parent
        return pose

    def floating(self, frame: FrameSpec) -> bool:
        return any(self.model.joint(j.name).floating for j in frame.joints)

    def place(self, parent_el, frame: FrameSpec, above: np.ndarray, top: bool) -> None:
        """Write ``frame`` under ``parent_el``; ``above`` is a joint-free transform to prepend."""
        pose = above @ pose_matrix(frame.pos, frame.quat)
        children = [c for c in self.children.get(frame.name, []) if not self.floating(c)]
        if top and self.skipped_world(frame):
            for child in children:
                self.place(parent_el, child, pose, top=True)
            return
        if frame.kind in _SITE_KINDS and not frame.joints:
            pos, quat = matrix_pos_quat(pose)
            name = frame.attrs.get(MJCF_NAME, frame.name)  # a site named like a body
            etree.SubElement(parent_el, "site", name=name, pos=fmt_vec(pos), quat=fmt_vec(quat))
            for child in children:  # frames on a site hang off the body the site is on
                self.place(parent_el, child, pose, top=top)
            return
        pos, quat = matrix_pos_quat(pose)
        body = etree.SubElement(
            parent_el, "body", name=frame.name, pos=fmt_vec(pos), quat=fmt_vec(quat)
        )
        for key, value in (frame.attrs.get(MJCF_BODY) or {}).items():
            if key not in body.attrib and key != "childclass":
                body.set(key, str(value))
        inertial = frame.attrs.get(MJCF_INERTIAL) or _urdf_inertial(frame)
        if inertial is None and frame.joints and not self.weld_has_mass(frame):
            inertial = _DEFAULT_INERTIAL  # MuJoCo needs mass on what moves
        if inertial is not None:
            etree.SubElement(body, "inertial", {k: str(v) for k, v in inertial.items()})
        for joint in frame.joints:
            self.joint(body, frame, joint)
        for geom in frame.attrs.get(MJCF_GEOMS, []) or []:
            if _needs_asset(geom):
                continue
            kept = {k: str(v) for k, v in geom.items() if k not in _GEOM_SKIP}
            etree.SubElement(body, "geom", kept)
        for child in children:
            self.place(body, child, np.eye(4), top=False)

    def weld_has_mass(self, frame: FrameSpec) -> bool:
        """Whether ``frame`` or a joint-free body welded below it has an inertial or a geom."""
        if frame.attrs.get(MJCF_INERTIAL) or _urdf_inertial(frame):
            return True
        if any(not _needs_asset(g) for g in frame.attrs.get(MJCF_GEOMS, []) or []):
            return True
        return any(
            self.weld_has_mass(child)
            for child in self.children.get(frame.name, [])
            if not child.joints and child.kind not in _SITE_KINDS
        )

    def joint(self, body, frame: FrameSpec, joint) -> None:
        module = self.model.joint(joint.name)
        try:
            elements = mjcf_joints(module)
        except ExportError as exc:
            raise ExportError(f"{self.spec.name}: body {frame.name!r}: {exc}") from exc
        for mj in elements:
            attrs = dict(mj.attrs)
            if len(elements) == 1:  # attributes the MJCF reader kept (damping, armature...)
                for key, value in joint.attrs.items():
                    if ":" not in key and key not in attrs and key not in _JOINT_SKIP:
                        attrs[key] = str(value)
            etree.SubElement(body, "joint", attrs)
        if joint.mimic is not None:
            mult, offset = joint.mimic.multiplier, joint.mimic.offset
            c0 = mult * self.refs.get(joint.mimic.leader, 0.0) + offset - joint.ref
            self.equalities.append(
                {
                    "joint1": joint.name,
                    "joint2": joint.mimic.leader,
                    "polycoef": fmt_vec((c0, mult, 0.0, 0.0, 0.0)),
                }
            )


def mjcf_tree(model) -> etree._Element:
    """The ``<mujoco>`` element :func:`write_mjcf` writes.

    Raises:
        ExportError: A joint cannot be expressed in MJCF (the message names it).
    """
    return _Writer(model).write()


def write_mjcf(model, path: str | Path) -> None:
    """Write ``model``'s current geometry as an MJCF file that MuJoCo compiles, checked.

    A model read from an MJCF file that MuJoCo compiles is written as that file with the
    identified quantities changed (:mod:`kinid.model.formats.mjcf_patch`), so its physics
    survive; any other model is written from scratch as described above. Before the file
    replaces ``path``, MuJoCo compiles it and its FK is compared with the model's
    (:func:`kinid.model.consumers.check_mjcf_export`); on failure nothing is written.

    Args:
        model: A :class:`kinid.KinematicModel`.
        path: Output ``.xml`` path.

    Raises:
        ExportError: A joint cannot be expressed in MJCF, or MuJoCo refuses the export or
            computes other poses (the message says which).
    """
    from kinid.model.consumers import check_mjcf_export
    from kinid.model.formats.mjcf_patch import patched_mjcf

    root = patched_mjcf(model, path)
    if root is None:
        root = mjcf_tree(model)

    try:
        atomic_write_xml(root, path, check=lambda tmp: check_mjcf_export(tmp, model))
    except ExportError as exc:  # the check's: the file was not written
        raise ExportError(f"{path}: export not written: {exc}") from None
