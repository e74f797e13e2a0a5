"""URDF writer: the current geometry of a :class:`kinid.KinematicModel` as a URDF file.

Written with lxml and :func:`kinid.formatting.fmt_vec`, so every number keeps full float64 precision
(yourdfpy's writer goes through Euler angles that lose digits near ±90° pitch). The file keeps, for
the same q, every frame's name and pose, every joint's name and the meaning of q:

- A frame ``F`` is written as the link ``F``. Its fixed transform and joints become a chain of URDF
  joints, built from each joint plugin's :meth:`~kinid.model.joint_type.JointType.to_urdf` steps
  (which bake MuJoCo's ``ref`` and a hinge's ``pos`` into the origins). The first URDF joint of
  kinid joint ``J`` is named ``J``, further ones ``J__2``, ``J__3``...; the link after URDF joint
  ``X`` that is not the last of the chain is the massless helper link ``F__X``. When the chain ends
  with a fixed transform that is not the identity (a hinge with ``pos`` ≠ 0), a fixed joint
  ``F__tail`` closes it; a frame without joints (sites, trackers, welded bodies) hangs off its
  parent by the fixed joint ``F__fixed``. The URDF reader folds a hinge's helper link and tail
  back into one frame (:mod:`kinid.model.formats.urdf_helpers`), so a file written here and
  read again is written with the same links.
- The root link is the model's only parentless frame when it is a joint-free frame at the
  identity (a URDF root link); otherwise a new link named ``model.world_name`` (or ``"world"``
  when that is unset or taken; ``_`` appended while taken) carries every parentless frame (MJCF
  top-level bodies and world sites) by fixed joints.
- A free joint becomes a ``floating`` joint from the root link whose origin is the frame's world
  pose (the joint-free frames above it composed), as kinid requires floating joints on bodies
  fixed to the world.
- Mimic joints become ``<mimic>``; links keep the XML kept by the URDF reader.
- Links and joints are written depth first (:func:`tree_order`), the order the reader reads them
  in, so trackers added by an identification are where the next export writes them.

Raises :class:`kinid.errors.ExportError` when a joint type has no URDF form (ball joints).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lxml import etree

from kinid.atomic import atomic_write_xml
from kinid.errors import ExportError
from kinid.formatting import fmt_float, fmt_vec
from kinid.geometry import pose_matrix
from kinid.model.export_checks import urdf_steps
from kinid.model.formats.urdf_helpers import fixed_joint_name, helper_link_name, tail_joint_name
from kinid.model.formats.urdf_reader import JOINT_EXTRA, URDF_ELEMENTS
from kinid.model.joint_type import UrdfStep
from kinid.model.spec import FrameSpec, ModelSpec

__all__ = [
    "write_urdf",
    "urdf_tree",
    "matrix_to_rpy",
    "FLOATING_BASES",
    "frame_steps",
    "root_link",
    "tree_order",
]

FLOATING_BASES = ("joint", "root")
"""How :func:`write_urdf` may write a floating body (see there)."""

_DEFAULT_EFFORT = "0"
_DEFAULT_VELOCITY = "0"


def matrix_to_rpy(rot: np.ndarray) -> np.ndarray:
    """URDF roll/pitch/yaw of a rotation matrix, such that ``Rz(y)·Ry(p)·Rx(r)`` reproduces it.

    Yaw comes from the first column; roll and pitch from ``Rz(yaw)ᵀ·R``, so the result
    reproduces the matrix to rounding error even at pitch ±90° (gimbal lock).
    """
    rot = np.asarray(rot, dtype=np.float64)
    yaw = np.arctan2(rot[1, 0], rot[0, 0]) if np.hypot(rot[0, 0], rot[1, 0]) > 1e-300 else 0.0
    cy, sy = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    rest = rz.T @ rot  # = Ry(p) · Rx(r)
    pitch = np.arctan2(-rest[2, 0], rest[0, 0])
    roll = np.arctan2(-rest[1, 2], rest[1, 1])
    return np.array([roll, pitch, yaw])


def _pose(frame: FrameSpec) -> np.ndarray:
    return pose_matrix(frame.pos, frame.quat)


def _origin(parent, matrix: np.ndarray) -> None:
    etree.SubElement(
        parent, "origin", xyz=fmt_vec(matrix[:3, 3]), rpy=fmt_vec(matrix_to_rpy(matrix[:3, :3]))
    )


class _Writer:
    def __init__(self, model, floating_base: str = "joint") -> None:
        if floating_base not in FLOATING_BASES:
            raise ExportError(
                f"floating_base={floating_base!r}; expected one of {', '.join(FLOATING_BASES)}"
            )
        self.floating_base = floating_base
        self.model = model
        self.spec: ModelSpec = model.to_spec()
        self.robot = etree.Element("robot", name=self.spec.name)
        self.links: list = []
        self.joints: list = []
        self.names = {f.name for f in self.spec.frames}

    def link(self, name: str, frame: FrameSpec | None = None) -> None:
        element = etree.Element("link", name=name)
        if frame is not None:
            for text in frame.attrs.get(URDF_ELEMENTS, []):
                element.append(etree.fromstring(text))
        self.links.append(element)

    def joint(
        self,
        name: str,
        parent: str,
        child: str,
        origin: np.ndarray,
        step: UrdfStep,
        attrs: dict[str, str],
        mimic,
    ) -> None:
        element = etree.Element("joint", name=name, type=step.type)
        _origin(element, origin)
        etree.SubElement(element, "parent", link=parent)
        etree.SubElement(element, "child", link=child)
        if step.type in ("revolute", "continuous", "prismatic"):
            etree.SubElement(element, "axis", xyz=fmt_vec(step.axis))
        if step.type in ("revolute", "prismatic") or (
            step.type == "continuous" and "urdf:effort" in attrs
        ):
            limit = etree.SubElement(element, "limit")
            if step.type != "continuous" and step.limits is not None:
                limit.set("lower", fmt_float(step.limits[0]))
                limit.set("upper", fmt_float(step.limits[1]))
            limit.set("effort", attrs.get("urdf:effort", _DEFAULT_EFFORT))
            limit.set("velocity", attrs.get("urdf:velocity", _DEFAULT_VELOCITY))
        if mimic is not None:
            etree.SubElement(
                element,
                "mimic",
                joint=mimic[0],
                multiplier=fmt_float(mimic[1]),
                offset=fmt_float(mimic[2]),
            )
        if JOINT_EXTRA in attrs:
            for extra in etree.fromstring(f"<x>{attrs[JOINT_EXTRA]}</x>"):
                element.append(extra)
        self.joints.append(element)

    def root_name(self) -> tuple[str, FrameSpec | None]:
        return root_link(self.spec)

    def fixed_world_pose(self, name: str | None) -> np.ndarray:
        """World pose of a frame whose ancestors are all joint-free."""
        pose = np.eye(4)
        while name is not None:
            frame = self.spec.frame(name)
            pose = _pose(frame) @ pose
            name = frame.parent
        return pose

    def frame(self, frame: FrameSpec, parent: str, above: np.ndarray) -> None:
        steps = frame_steps(self.model, self.spec.name, frame, above)
        link_above = parent
        for k, (name, step, attrs, mimic) in enumerate(steps):
            last = k == len(steps) - 1
            child = frame.name if last else helper_link_name(frame.name, name)
            if last:
                self.link(child, frame)
            else:
                self.link(child)
            self.joint(name, link_above, child, step.origin, step, attrs, mimic)
            link_above = child

    def floating_root(self) -> tuple[FrameSpec, set[str]]:
        """The floating body written as the root link, and the frames of its subtree."""
        floating = [
            f for f in self.spec.frames if any(self.model.joint(j.name).floating for j in f.joints)
        ]
        if len(floating) != 1:
            raise ExportError(
                f"{self.spec.name}: floating_base='root' needs exactly one floating body; the "
                f"model has {len(floating)}"
                + (f" ({', '.join(f.name for f in floating)})" if floating else "")
            )
        base = floating[0]
        subtree = {base.name}
        for frame in self.spec.frames:
            if frame.parent in subtree:
                subtree.add(frame.name)
        above, name = set(), base.parent
        while name is not None:
            above.add(name)
            name = self.spec.frame(name).parent
        stray = [f.name for f in self.spec.frames if f.name not in subtree | above]
        if stray or any(self.spec.frame(n).joints for n in above):
            raise ExportError(
                f"{self.spec.name}: floating_base='root' writes the floating body "
                f"{base.name!r} as the root link; frames outside it cannot be written: "
                + ", ".join(stray or sorted(above))
            )
        return base, subtree

    def write(self) -> etree._Element:
        if self.floating_base == "root":
            root_frame, subtree = self.floating_root()
            root = root_frame.name
        else:
            root, root_frame = self.root_name()
            subtree = self.names
        self.link(root, root_frame)
        for frame in tree_order(self.spec.frames):
            if frame is root_frame or frame.name not in subtree:
                continue
            if any(self.model.joint(j.name).floating for j in frame.joints):
                # a floating joint hangs off the root link; its joint-free ancestors are composed
                self.frame(frame, root, self.fixed_world_pose(frame.parent))
            else:
                self.frame(frame, frame.parent if frame.parent is not None else root, np.eye(4))
        for text in self.spec.attrs.get(URDF_ELEMENTS, []):
            self.robot.append(etree.fromstring(text))
        for element in self.links + self.joints:
            self.robot.append(element)
        return self.robot


def tree_order(frames: list[FrameSpec]) -> list[FrameSpec]:
    """``frames`` depth first, each frame's children in their order: the URDF reader's order.

    Links and joints written in this order are read back in it, so that a model whose frames
    were added out of it (trackers) is written the same way the first time and the next.
    """
    below: dict[str | None, list[FrameSpec]] = {None: []}
    for frame in frames:
        below.setdefault(frame.name, [])
        below.setdefault(frame.parent, []).append(frame)
    out: list[FrameSpec] = []
    stack = list(reversed(below[None]))
    while stack:
        frame = stack.pop()
        out.append(frame)
        stack.extend(reversed(below[frame.name]))
    return out


def root_link(spec: ModelSpec) -> tuple[str, FrameSpec | None]:
    """The root link's name, and the frame that is it (None when a new world link is made).

    The model's only parentless frame when it is joint-free at the identity; otherwise a new
    link named ``spec.world_name`` (or ``"world"`` when unset or taken; ``_`` appended while
    taken) that carries every parentless frame.
    """
    names = {f.name for f in spec.frames}
    roots = [f for f in spec.frames if f.parent is None]
    if len(roots) == 1 and not roots[0].joints and np.array_equal(_pose(roots[0]), np.eye(4)):
        return roots[0].name, roots[0]
    name = spec.world_name if spec.world_name not in (None, *names) else "world"
    while name in names:
        name += "_"
    return name, None


def frame_steps(model, model_name: str, frame: FrameSpec, above: np.ndarray) -> list[tuple]:
    """The chain of URDF joints that places ``frame``: ``(name, UrdfStep, attrs, mimic)`` each.

    The fixed transform (after ``above``) and each joint plugin's
    :meth:`~kinid.model.joint_type.JointType.to_urdf` steps, the first URDF joint of kinid joint
    ``J`` named ``J``, further ones ``J__2``...; a closing fixed step ``F__tail`` (``F__fixed``
    for a joint-free frame) when a transform is left over. ``mimic`` is the step's own coupling
    or, for a mimic joint, its leader's.

    Raises:
        ExportError: A joint without a URDF form (names the body).
    """
    pending = above @ _pose(frame)
    steps: list[tuple[str, UrdfStep, dict, object]] = []
    for joint in frame.joints:
        try:
            joint_steps, tail = urdf_steps(model.joint(joint.name))
        except ExportError as exc:
            raise ExportError(f"{model_name}: body {frame.name!r}: {exc}") from exc
        for k, step in enumerate(joint_steps):
            name = joint.name if k == 0 else f"{joint.name}__{k + 1}"
            mimic = step.mimic
            if mimic is None and joint.mimic is not None and step.type != "fixed":
                mimic = (joint.mimic.leader, joint.mimic.multiplier, joint.mimic.offset)
            origin = pending @ step.origin
            steps.append(
                (name, UrdfStep(origin, step.type, step.axis, step.limits), joint.attrs, mimic)
            )
            pending = np.eye(4)
        pending = pending @ tail
    if not steps or not np.array_equal(pending, np.eye(4)):
        name = fixed_joint_name(frame.name) if not steps else tail_joint_name(frame.name)
        steps.append((name, UrdfStep(pending, "fixed"), {}, None))
    return steps


def urdf_tree(model, floating_base: str = "joint") -> etree._Element:
    """The ``<robot>`` element :func:`write_urdf` writes.

    Raises:
        ExportError: A joint cannot be expressed in URDF (the message names it).
    """
    return _Writer(model, floating_base).write()


def write_urdf(model, path: str | Path, floating_base: str = "joint") -> None:
    """Write ``model``'s current geometry as a URDF file (full float64 precision), checked.

    Before the file replaces ``path``, yourdfpy reads it and its link poses are compared with the
    model's FK (:func:`kinid.model.consumers.check_urdf_export`); on failure nothing is written.

    Args:
        model: A :class:`kinid.KinematicModel`.
        path: Output ``.urdf`` path.
        floating_base: How a floating (free-joint) body is written: ``joint``, a ``floating``
            joint from a world link (ROS, yourdfpy); or ``root``, the body as the root link with
            no joint (what pinocchio and pytorch-kinematics load, adding the floating base
            themselves; poses in the file are then relative to that body).

    Raises:
        ExportError: A joint cannot be expressed in URDF (e.g. a ball joint; names the joint), or
            yourdfpy refuses the export or computes other poses.
    """
    from kinid.model.consumers import check_urdf_export

    robot = urdf_tree(model, floating_base)
    base = robot.find("link").get("name") if floating_base == "root" else None

    try:
        atomic_write_xml(robot, path, check=lambda tmp: check_urdf_export(tmp, model, base=base))
    except ExportError as exc:  # the check's: the file was not written
        raise ExportError(f"{path}: export not written: {exc}") from None
