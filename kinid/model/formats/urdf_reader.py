"""URDF reader: a ``<robot>`` file becomes a :class:`kinid.model.spec.ModelSpec`.

The semantics follow yourdfpy (and the URDF specification): the root link is the world frame of
the model (``FrameSpec(parent=None)`` at the identity); each joint places its child link at
``parent · origin(xyz, rpy) · M(q)`` with ``rpy`` read as fixed-axis roll, pitch, yaw
(``Rz(yaw) · Ry(pitch) · Rx(roll)``) and a missing ``<axis>`` meaning ``(1, 0, 0)``. Links come out
parents first. The file is parsed with lxml, so every error names the file, the element and its
line; the tree is checked here (missing links, loops, several roots, a link with two parents)
rather than left to a library that only logs warnings. The helper link and fixed tail joint the
URDF writer adds for a hinge whose pivot is off its origin are folded back into one frame
(:func:`kinid.model.formats.urdf_helpers.fold_helpers`), so round trips do not grow the tree.

What kinematics does not use is kept for writing back: each link's child elements (``<visual>``,
``<collision>``, ``<inertial>``...) as XML strings in ``FrameSpec.attrs["urdf_elements"]``, the
robot's other top-level elements (materials, transmissions...) in
``ModelSpec.attrs["urdf_elements"]``, and per joint ``urdf:effort``/``urdf:velocity`` (from
``<limit>``) and the XML of the joint's other children (``<dynamics>``, ``<calibration>``,
``<safety_controller>``, extension elements) in ``JointSpec.attrs["urdf:extra"]``. Each joint
type then gets its whole ``<joint>`` element
(:class:`kinid.model.joint_element.JointElement`: attributes and children such as ``<limit>``) in
:meth:`kinid.JointType.read_spec`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lxml import etree

from kinid.errors import ModelFileError, ModelStructureError
from kinid.geometry import np_axis_angle_quat, np_matrix_to_quat, np_quat_to_matrix
from kinid.model.formats.urdf_helpers import fold_helpers
from kinid.model.joint_element import URDF, JointElement
from kinid.model.spec import FrameSpec, JointSpec, MimicSpec, ModelSpec
from kinid.plugins.manager import joint_types

__all__ = ["read_urdf", "rpy_to_matrix", "URDF_ELEMENTS", "JOINT_EXTRA"]

URDF_ELEMENTS = "urdf_elements"
"""Key of ``FrameSpec.attrs`` / ``ModelSpec.attrs`` holding kept XML element strings."""
JOINT_EXTRA = "urdf:extra"
"""Key of ``JointSpec.attrs`` holding the joint's kept XML (dynamics, calibration...)."""
_JOINT_OWN_TAGS = ("origin", "parent", "child", "axis", "limit", "mimic")
"""A joint's children the reader interprets; every other child is kept as XML for writing back."""


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll/pitch/yaw as a rotation matrix ``Rz(y) · Ry(p) · Rx(r)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


class _Reader:
    """State of one file being read (the path for messages, the registry)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.registry = joint_types()

    def error(self, reason: str, element=None, where: str | None = None, structure: bool = False):
        cls = ModelStructureError if structure else ModelFileError
        line = getattr(element, "sourceline", None)
        return cls(reason, path=self.path, element=where or _describe(element), line=line)

    def floats(self, element, attr: str, n: int, default: str, where: str) -> np.ndarray:
        text = element.get(attr, default)
        try:
            values = np.array([float(v) for v in text.split()], dtype=np.float64)
        except ValueError:
            values = None
        if values is None or values.shape != (n,) or not np.all(np.isfinite(values)):
            raise self.error(
                f"{attr}={text!r} is not {n} finite numbers", element, f"{where}: <{element.tag}>"
            )
        return values

    def number(self, element, attr: str, default: str | None, where: str) -> float | None:
        text = element.get(attr, default)
        if text is None:
            return None
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not np.isfinite(value):
            raise self.error(
                f"{attr}={text!r} is not a finite number", element, f"{where}: <{element.tag}>"
            )
        return value


def _describe(element) -> str | None:
    if element is None:
        return None
    name = element.get("name")
    return f"<{element.tag} name={name!r}>" if name is not None else f"<{element.tag}>"


def _parse(path: Path):
    try:
        tree = etree.parse(str(path), etree.XMLParser(remove_comments=True, remove_blank_text=True))
    except etree.XMLSyntaxError as exc:
        raise ModelFileError(f"malformed XML: {exc.msg}", path=path, line=exc.lineno) from exc
    except OSError as exc:
        raise ModelFileError(f"cannot read file: {exc}", path=path) from exc
    return tree.getroot()


def read_urdf(path: str | Path) -> ModelSpec:
    """Read a URDF file.

    Args:
        path: The ``.urdf`` file.

    Returns:
        The model's tree; the root link is a ``link`` frame at the identity. The writer's hinge
        helpers are folded back into their frames (:mod:`kinid.model.formats.urdf_helpers`).

    Raises:
        ModelFileError: Malformed XML (with its line), no ``<robot>``, a missing name or
            attribute, a value that is not a number.
        ModelStructureError: A joint whose parent or child link does not exist, a link with two
            parent joints, a kinematic loop, several root links, a mimic of a missing joint.
        UnknownNameError: A joint type no plugin reads (lists the known URDF types).
    """
    path = Path(path)
    reader = _Reader(path)
    robot = _parse(path)
    if robot.tag != "robot":
        raise reader.error(f"root element is <{robot.tag}>, expected <robot>", robot)
    links, joints, extra = {}, [], []
    for element in robot:
        if not isinstance(element.tag, str):
            continue
        if element.tag == "link":
            name = element.get("name")
            if not name:
                raise reader.error("<link> has no name", element)
            if name in links:
                raise reader.error(f"duplicate link name {name!r}", element, structure=True)
            links[name] = element
        elif element.tag == "joint":
            joints.append(element)
        else:
            extra.append(etree.tostring(element, encoding="unicode").strip())
    if not links:
        raise reader.error("<robot> has no <link>", robot)
    children = _check_joints(reader, links, joints)
    order = _topological(reader, links, children)
    child_joint = {child: joint for joint, (_parent, child) in children.items()}
    joint_names = {j.get("name") for j in joints}
    frames = []
    for link_name in order:
        link = links[link_name]
        attrs = {
            URDF_ELEMENTS: [
                etree.tostring(e, encoding="unicode").strip()
                for e in link
                if isinstance(e.tag, str)
            ]
        }
        joint = child_joint.get(link_name)
        if joint is None:
            frames.append(FrameSpec(name=link_name, parent=None, kind="link", attrs=attrs))
            continue
        frames.append(_frame(reader, joint, children[joint][0], link_name, attrs, joint_names))
    frames = fold_helpers(frames)
    root = frames[0]
    world = root.name if not root.attrs[URDF_ELEMENTS] else None
    return ModelSpec(
        name=robot.get("name", path.stem),
        frames=frames,
        source=str(path),
        world_name=world,
        attrs={URDF_ELEMENTS: extra},
    )


def _check_joints(reader: _Reader, links: dict, joints: list) -> dict:
    """Validate joint names/links; return joint element → (parent link, child link)."""
    out: dict = {}
    seen: dict[str, object] = {}
    parent_of: dict[str, object] = {}
    for joint in joints:
        name = joint.get("name")
        if not name:
            raise reader.error("<joint> has no name", joint)
        where = f"<joint name={name!r}>"
        if name in seen:
            raise reader.error(f"duplicate joint name {name!r}", joint, structure=True)
        seen[name] = joint
        if joint.get("type") is None:
            raise reader.error("joint has no type attribute", joint)
        ends = []
        for tag in ("parent", "child"):
            element = joint.find(tag)
            link = None if element is None else element.get("link")
            if not link:
                raise reader.error(f"joint has no <{tag} link=...>", joint)
            if link not in links:
                raise reader.error(
                    f"{tag} link {link!r} does not exist; links: " + ", ".join(links),
                    element,
                    f"{where}: <{tag}>",
                    structure=True,
                )
            ends.append(link)
        parent, child = ends
        if child in parent_of:
            other = parent_of[child].get("name")
            raise reader.error(
                f"link {child!r} has two parent joints ({other!r} and {name!r})",
                joint,
                structure=True,
            )
        parent_of[child] = joint
        out[joint] = (parent, child)
    return out


def _topological(reader: _Reader, links: dict, children: dict) -> list[str]:
    """Link names parents first (depth first, file order); checks roots and loops."""
    has_parent = {child for _parent, child in children.values()}
    roots = [name for name in links if name not in has_parent]
    if len(roots) > 1:
        raise reader.error(
            "several root links (links without a parent joint): "
            + ", ".join(roots)
            + "; a URDF tree has exactly one",
            links[roots[1]],
            structure=True,
        )
    below: dict[str, list[str]] = {name: [] for name in links}
    for parent, child in children.values():
        below[parent].append(child)
    order: list[str] = []
    stack = list(roots)
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(reversed(below[name]))
    if len(order) != len(links):
        loop = [name for name in links if name not in set(order)]
        raise reader.error(
            "kinematic loop through links " + ", ".join(loop), links[loop[0]], structure=True
        )
    return order


def _frame(
    reader: _Reader, joint, parent: str, child: str, attrs: dict, joint_names: set
) -> FrameSpec:
    name = joint.get("name")
    where = f"<joint name={name!r}>"
    kind = joint.get("type")
    cls = reader.registry.for_format("urdf_types", kind, context=f"{reader.path}: {where}")
    origin = joint.find("origin")
    xyz, rpy = np.zeros(3), np.zeros(3)
    if origin is not None:
        xyz = reader.floats(origin, "xyz", 3, "0 0 0", where)
        rpy = reader.floats(origin, "rpy", 3, "0 0 0", where)
    axis_el = joint.find("axis")
    axis = np.array([1.0, 0.0, 0.0])
    if axis_el is not None:
        axis = reader.floats(axis_el, "xyz", 3, "1 0 0", where)
        if kind not in ("fixed", "floating") and not np.linalg.norm(axis) > 0:
            raise reader.error("axis is the zero vector", axis_el, f"{where}: <axis>")
    jattrs: dict[str, str] = {}
    joint_range = None
    limit = joint.find("limit")
    if limit is not None:
        for key in ("effort", "velocity"):
            value = reader.number(limit, key, None, where)
            if value is not None:
                jattrs[f"urdf:{key}"] = limit.get(key)
        if kind in ("revolute", "prismatic") and (
            "lower" in limit.attrib or "upper" in limit.attrib
        ):
            # as yourdfpy: a <limit> with only effort/velocity (wheels) leaves the joint unlimited
            lower = reader.number(limit, "lower", "0", where)
            upper = reader.number(limit, "upper", "0", where)
            joint_range = (lower, upper)
    extra = [
        etree.tostring(e, encoding="unicode").strip()
        for e in joint
        if isinstance(e.tag, str) and e.tag not in _JOINT_OWN_TAGS
    ]
    if extra:
        jattrs[JOINT_EXTRA] = "".join(extra)
    mimic = None
    mimic_el = joint.find("mimic")
    if mimic_el is not None and kind == "fixed":
        # a fixed joint has no coordinate to couple (the Talos URDFs have such mimics): the
        # element is kept for writing back, but couples nothing
        kept = jattrs.get(JOINT_EXTRA, "") + etree.tostring(mimic_el, encoding="unicode").strip()
        jattrs[JOINT_EXTRA] = kept
    elif mimic_el is not None and mimic_el.get("joint") not in joint_names:
        # yourdfpy holds such a joint at q = offset; so does kinid, as a fixed joint there
        offset = reader.number(mimic_el, "offset", "0", where)
        held = _held_motion(kind, axis, offset)
        origin_pose = np.eye(4)
        origin_pose[:3, :3], origin_pose[:3, 3] = rpy_to_matrix(rpy), xyz
        pose = origin_pose @ held
        jattrs["urdf:held"] = f"{kind} joint mimicking {mimic_el.get('joint')!r}, which is absent"
        kept = jattrs.get(JOINT_EXTRA, "") + etree.tostring(mimic_el, encoding="unicode").strip()
        jattrs[JOINT_EXTRA] = kept
        cls = reader.registry.for_format("urdf_types", "fixed", context=f"{reader.path}: {where}")
        spec = JointSpec(name=name, type=cls.type_name, axis=axis, attrs=jattrs)
        if cls.reads_element:
            element = JointElement(URDF, joint, dict(joint.attrib), str(reader.path))
            spec = cls.read_spec(spec, element)
        return FrameSpec(
            name=child,
            parent=parent,
            pos=pose[:3, 3],
            quat=np_matrix_to_quat(pose[:3, :3]),
            joints=[spec],
            kind="link",
            attrs=attrs,
        )
    elif mimic_el is not None:
        leader = mimic_el.get("joint")
        mimic = MimicSpec(
            leader,
            reader.number(mimic_el, "multiplier", "1", where),
            reader.number(mimic_el, "offset", "0", where),
        )
    spec = JointSpec(
        name=name, type=cls.type_name, axis=axis, range=joint_range, mimic=mimic, attrs=jattrs
    )
    if cls.reads_element:  # only then is a lazily registered type imported
        spec = cls.read_spec(spec, JointElement(URDF, joint, dict(joint.attrib), str(reader.path)))
    quat = np_matrix_to_quat(rpy_to_matrix(rpy))
    return FrameSpec(
        name=child, parent=parent, pos=xyz, quat=quat, joints=[spec], kind="link", attrs=attrs
    )


def _held_motion(kind: str, axis: np.ndarray, value: float) -> np.ndarray:
    """The (4, 4) motion of a ``kind`` joint along unit ``axis`` at coordinate ``value``."""
    out = np.eye(4)
    unit = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 0 else axis
    if kind in ("revolute", "continuous"):
        out[:3, :3] = np_quat_to_matrix(np_axis_angle_quat(unit, value))
    elif kind == "prismatic":
        out[:3, 3] = unit * value
    return out
