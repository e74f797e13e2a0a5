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
- Every body gets an ``<inertial>``: the one the MJCF reader kept (``FrameSpec.attrs
  ["mjcf_inertial"]``), else the link's URDF ``<inertial>`` when MuJoCo accepts it, else a tiny
  one (``mass="0.001"``) so that kinematic-only models compile. Geoms kept by the MJCF reader
  (``FrameSpec.attrs["mjcf_geoms"]``) are written back unless they need assets (meshes, hfields).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lxml import etree

from kinid.atomic import atomic_write_xml
from kinid.errors import ExportError
from kinid.formatting import fmt_float, fmt_vec
from kinid.geometry import matrix_pos_quat, pose_matrix
from kinid.model.formats.mjcf_reader import MJCF_BODY, MJCF_GEOMS, MJCF_INERTIAL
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
        tensor = np.array(
            [[full[0], full[3], full[4]], [full[3], full[1], full[5]], [full[4], full[5], full[2]]]
        )
        eig = np.linalg.eigvalsh(tensor)
        if not (mass > 0 and eig[0] > 0 and 2 * eig.max() <= eig.sum() * (1 + 1e-9)):
            return None
        rot = rpy_to_matrix(rpy)
        body = rot @ tensor @ rot.T  # MJCF's fullinertia is in the body frame, with no quat
        values = (body[0, 0], body[1, 1], body[2, 2], body[0, 1], body[0, 2], body[1, 2])
        return {"pos": fmt_vec(xyz), "mass": fmt_float(mass), "fullinertia": fmt_vec(values)}
    return None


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
            etree.SubElement(
                parent_el, "site", name=frame.name, pos=fmt_vec(pos), quat=fmt_vec(quat)
            )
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
        inertial = frame.attrs.get(MJCF_INERTIAL) or _urdf_inertial(frame) or _DEFAULT_INERTIAL
        etree.SubElement(body, "inertial", {k: str(v) for k, v in inertial.items()})
        for joint in frame.joints:
            self.joint(body, frame, joint)
        for geom in frame.attrs.get(MJCF_GEOMS, []) or []:
            if any(key in geom for key in ("mesh", "hfield")) or geom.get("type") in _ASSET_GEOMS:
                continue
            kept = {k: str(v) for k, v in geom.items() if k not in _GEOM_SKIP}
            etree.SubElement(body, "geom", kept)
        for child in children:
            self.place(body, child, np.eye(4), top=False)

    def joint(self, body, frame: FrameSpec, joint) -> None:
        module = self.model.joint(joint.name)
        try:
            elements = module.to_mjcf()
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
    """Write ``model``'s current geometry as an MJCF file that MuJoCo compiles.

    Args:
        model: A :class:`kinid.KinematicModel`.
        path: Output ``.xml`` path.

    Raises:
        ExportError: A joint cannot be expressed in MJCF.
    """
    root = mjcf_tree(model)
    atomic_write_xml(root, path)
