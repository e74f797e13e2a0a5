"""Read MJCF (MuJoCo XML) into a :class:`kinid.model.spec.ModelSpec`, matching ``mj_kinematics``.

The file is parsed with lxml, not with MuJoCo, so kinematic-only files (no masses) load.
Supported: ``<compiler angle eulerseq autolimits>``, every orientation attribute, ``<default>``
classes with ``class``/``childclass``, nested ``<frame>`` elements, ``<include>``, sites, hinge /
slide / ball / free joints (and joint types of plugins, by their ``mjcf_types``), several joints per
body, and ``<equality><joint>`` couplings. Geoms and inertials are kept for the writer only.

Frames of the spec, in order: the world body's sites (parent None), then every body in MuJoCo's
order (depth-first pre-order, world = id 0) each followed by its sites (``kind="site"``). The
world body itself is not a frame.

Names (:mod:`kinid.model.formats.mjcf_names`): bodies, sites and joints each have their own
namespace, as in MuJoCo; a site named like a body is the frame ``site:<name>``. An unnamed body
is called ``body_<id>`` with MuJoCo's body id (first body = 1), an unnamed joint ``joint_<id>``
and an unnamed site ``site_<id>`` with MuJoCo's joint / site ids (0-based, in body order, world
sites first); should such a name be taken, ``_2``, ``_3``... is appended. Every frame's MuJoCo id
(body id, or site id) is ``FrameSpec.attrs["mjcf_id"]``, a site's name in the file
``FrameSpec.attrs["mjcf_name"]``.

``<compiler coordinate="global">`` is refused, as MuJoCo refuses it; ``<replicate>``,
``<attach>``, ``<composite>`` and ``<flexcomp>`` are refused with one line naming the element.
Everything else the reader does not model kinematically (assets, actuators, sensors, tendons,
contacts, keyframes, options) is left to the MJCF export, which edits the source file
(:mod:`kinid.model.formats.mjcf_patch`).

Units: with ``angle="degree"`` (MuJoCo's default) the ``ref``/``range``/``springref`` of joint
types whose ``angular`` flag is set (hinge, ball, and plugin types that say so) are converted to
radians; other types get them as written.

``<equality><joint joint1="A" joint2="B" polycoef="c0 c1 0 0 0">`` (active, linear) makes A a
mimic of B: MuJoCo's ``qA - refA = c0 + c1 (qB - refB)`` becomes ``qA = c1 qB + (refA + c0 -
c1 refB)``. kinid enforces it kinematically; ``mj_kinematics`` does not (MuJoCo enforces it as a
constraint during simulation), so compare against MuJoCo with q that satisfy it. Other equality
constraints are ignored.

Kept for the writer: ``FrameSpec.attrs["mjcf_inertial"]`` (the ``<inertial>`` attributes, a
rotation as ``quat``), ``FrameSpec.attrs["mjcf_geoms"]`` (geom attributes after defaults, without
``class``, ``pos``/``quat`` or ``fromto`` in the body frame), ``FrameSpec.attrs["mjcf_body"]``
(other body attributes), ``FrameSpec.attrs["mjcf_site"]`` of a site (its attributes after
defaults but its name and pose) and ``JointSpec.attrs`` (the other joint attributes after
defaults). Each joint type then gets the joint's element with its attributes after defaults, the
``<frame>`` around it and the angle unit (:class:`kinid.model.joint_element.JointElement`) in
:meth:`kinid.JointType.read_spec`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from kinid.errors import ModelStructureError
from kinid.formatting import fmt_float
from kinid.geometry import pose_matrix
from kinid.model.formats.mjcf_defaults import DefaultClasses, MjcfSource, joint_limits, parse_bool
from kinid.model.formats.mjcf_names import name_all
from kinid.model.formats.mjcf_orientation import (
    IDENTITY,
    ORIENTATION_ATTRS,
    Compiler,
    Where,
    compose,
    geom_attrs,
    inertial_attrs,
    orientation,
    parse_floats,
    placement,
    rotate,
)
from kinid.model.joint_element import MJCF, JointElement
from kinid.model.spec import FrameSpec, JointSpec, MimicSpec, ModelSpec

__all__ = [
    "read_mjcf",
    "MJCF_GEOMS",
    "MJCF_INERTIAL",
    "MJCF_BODY",
    "MJCF_SITE",
    "MJCF_ID",
    "MJCF_NAME",
]

MJCF_GEOMS = "mjcf_geoms"
"""``FrameSpec.attrs`` key: list of geom attribute dicts in the body frame."""
MJCF_INERTIAL = "mjcf_inertial"
"""``FrameSpec.attrs`` key: the body's ``<inertial>`` attributes."""
MJCF_BODY = "mjcf_body"
"""``FrameSpec.attrs`` key: other ``<body>`` attributes (``mocap``, ``gravcomp``...)."""
MJCF_SITE = "mjcf_site"
"""``FrameSpec.attrs`` key of a site: its attributes after defaults other than name and pose."""
MJCF_ID = "mjcf_id"
"""``FrameSpec.attrs`` key: the frame's MuJoCo id (a body id for bodies, a site id for sites)."""
MJCF_NAME = "mjcf_name"
"""``FrameSpec.attrs`` key of a named site: its name in the file (the frame may be ``site:...``)."""

_JOINT_OWN = {"name", "type", "pos", "axis", "ref", "range", "limited", "class"}
_BODY_OWN = {"name", "pos", "childclass", *ORIENTATION_ATTRS}
_SITE_OWN = {"name", "pos", "fromto", "class", *ORIENTATION_ATTRS}
_UNSUPPORTED = {"replicate", "attach", "composite", "flexcomp"}


@dataclass
class _Item:
    """A joint or site read from the file, placed in its body's frame."""

    attrs: dict[str, str]
    where: Where
    pos: np.ndarray
    quat: np.ndarray
    axis: np.ndarray | None = None
    name: str = ""
    element: etree._Element | None = None  # a joint's element (for its type's read_spec)
    frame: np.ndarray | None = None  # (4, 4) a joint's <frame> in its body
    xml_name: str | None = None  # a site's name in the file


@dataclass
class _Body:
    id: int
    parent: int | None
    explicit: str | None
    where: Where
    pos: np.ndarray
    quat: np.ndarray
    joints: list[_Item] = field(default_factory=list)
    sites: list[_Item] = field(default_factory=list)
    attrs: dict = field(default_factory=dict)
    specs: list[JointSpec] = field(default_factory=list)
    name: str = ""


def read_mjcf(path: str | Path) -> ModelSpec:
    """Parse an MJCF file.

    Args:
        path: The main model file.

    Returns:
        The kinematic tree with MuJoCo's frames, ready for :class:`kinid.KinematicModel`.

    Raises:
        ModelFileError: Unreadable or malformed file (with its line), a bad number or attribute.
        ModelStructureError: A wrong root element, duplicate names, an unknown
            default class, a misplaced free joint, a bad include.
        UnknownNameError: A joint type that no plugin reads from MJCF.
    """
    return _Reader(Path(path)).read()


class _Reader:
    def __init__(self, path: Path) -> None:
        from kinid.plugins.manager import joint_types

        self.path = path
        self.source = MjcfSource(path)
        self.registry = joint_types()
        self.defaults = DefaultClasses()
        self.compiler = Compiler()
        self.bodies: list[_Body] = []

    def where(self, element: etree._Element, path: Path) -> Where:
        return self.source.where(element, path)

    # --- top level ---------------------------------------------------------------------------

    def read(self) -> ModelSpec:
        root = self.source.root
        if root.tag != "mujoco":
            raise self.where(root, self.path).error(
                f"root element must be <mujoco>, not <{root.tag}>", ModelStructureError
            )
        sections = list(self.source.children(root, self.path))
        for element, path in sections:
            if element.tag == "compiler":
                where = self.where(element, path)
                self.compiler = self.compiler.updated(dict(element.attrib), where)
        for element, path in sections:
            if element.tag == "default":
                self.defaults.add_section(element, path, self.source)
        worlds = [(el, p) for el, p in sections if el.tag == "worldbody"]
        # no <worldbody> (a file of assets or defaults): MuJoCo compiles it to the world alone
        world = _Body(0, None, "world", self.where(root, self.path), *IDENTITY)
        self.bodies.append(world)
        pending: list[tuple[etree._Element, Path, np.ndarray, np.ndarray, str | None]] = []
        for element, path in worlds:
            childclass = element.get("childclass")
            if childclass:
                self.defaults.check(childclass, self.where(element, path))
            self._content(world, element, path, IDENTITY, childclass or None, pending)
        self._bodies(pending, world)
        name_all(self.bodies)
        joints = self._joint_specs()
        for element, path in sections:
            if element.tag == "equality":
                self._equalities(element, path, joints)
        return self._spec(root)

    # --- bodies ------------------------------------------------------------------------------

    def _resolve(self, element, path, childclass: str | None) -> tuple[dict, dict, Where]:
        """Own attributes (without ``class``), class defaults, and location of an element."""
        where = self.where(element, path)
        own = dict(element.attrib)
        name = own.pop("class", None)
        cls = self.defaults.check(name, where) if name else (childclass or self.defaults.root)
        return own, self.defaults.attrs(element.tag, cls), where

    def _content(self, body: _Body, element, path, frame, childclass, pending) -> None:
        """Read the children of a body, frame or worldbody; child bodies go to ``pending``."""
        for child, child_path in self.source.children(element, path):
            tag = child.tag
            if tag in ("body", "frame"):
                where = self.where(child, child_path)
                own = dict(child.attrib)
                quat = orientation(own, self.compiler, where)
                pos = parse_floats(own.get("pos", "0 0 0"), 3, "pos", where)
                pose = compose(*frame, pos, IDENTITY[1] if quat is None else quat)
                inner = own.get("childclass")
                inner = self.defaults.check(inner, where) if inner else childclass
                if tag == "body":
                    pending.append((child, child_path, *pose, inner))
                else:
                    self._content(body, child, child_path, pose, inner, pending)
            elif tag in ("joint", "freejoint"):
                self._joint(body, child, child_path, frame, childclass)
            elif tag == "site":
                own, default, where = self._resolve(child, child_path, childclass)
                pos, quat = placement(own, default, self.compiler, where, frame)
                body.sites.append(_Item({**default, **own}, where, pos, quat))
            elif tag == "geom" and body.id > 0:
                own, default, where = self._resolve(child, child_path, childclass)
                geom = geom_attrs(own, default, self.compiler, where, frame)
                body.attrs.setdefault(MJCF_GEOMS, []).append(geom)
            elif tag == "inertial" and body.id > 0:
                where = self.where(child, child_path)
                inertial = inertial_attrs(dict(child.attrib), self.compiler, where, frame)
                body.attrs[MJCF_INERTIAL] = inertial
            elif tag in _UNSUPPORTED:
                raise self.where(child, child_path).error(
                    f"<{tag}> is not supported by kinid's MJCF reader; expand it first "
                    "(e.g. save the model from MuJoCo with mj_saveLastXML)"
                )

    def _bodies(self, pending, parent: _Body) -> None:
        for element, path, pos, quat, childclass in pending:
            where = self.where(element, path)
            body = _Body(len(self.bodies), parent.id, element.get("name") or None, where, pos, quat)
            extra = {k: v for k, v in element.attrib.items() if k not in _BODY_OWN}
            if extra:
                body.attrs[MJCF_BODY] = extra
            self.bodies.append(body)
            inner: list = []
            self._content(body, element, path, IDENTITY, childclass, inner)
            self._bodies(inner, body)

    # --- joints ------------------------------------------------------------------------------

    def _joint(self, body: _Body, element, path, frame, childclass) -> None:
        if element.tag == "freejoint":
            where = self.where(element, path)
            attrs = {**element.attrib, "type": "free"}
        else:
            own, default, where = self._resolve(element, path, childclass)
            attrs = {**default, **own}
        if body.id == 0:
            raise where.error("joints are not allowed in <worldbody>", ModelStructureError)
        pos = parse_floats(attrs.get("pos", "0 0 0"), 3, "pos", where)
        axis = parse_floats(attrs.get("axis", "0 0 1"), 3, "axis", where)
        # the axis stays in the <frame>'s coordinates until it is normalised in _joint_spec
        pos = frame[0] + rotate(frame[1], pos)
        item = _Item(attrs, where, pos, frame[1], axis, element=element, frame=pose_matrix(*frame))
        body.joints.append(item)

    def _joint_spec(self, body: _Body, item: _Item) -> JointSpec:
        attrs, where = item.attrs, item.where
        mjcf_type = attrs.get("type", "hinge")
        cls = self.registry.for_format("mjcf_types", mjcf_type, context=where.context())
        if cls.floating and (body.parent != 0 or len(body.joints) != 1):
            raise where.error(
                f"a {mjcf_type} joint must be the only joint of a top-level body (a child of "
                "<worldbody>)",
                ModelStructureError,
            )
        axis = item.axis
        angular = cls.angular
        if mjcf_type not in ("ball", "free"):
            if np.linalg.norm(axis) < 1e-14:
                raise where.error("attribute axis has zero length")
            axis = axis / np.linalg.norm(axis)
        axis = rotate(item.quat, axis)
        ref = float(parse_floats(attrs.get("ref", "0"), 1, "ref", where)[0])
        if cls.ndof != 1:  # MuJoCo ignores ref for ball and free joints
            ref = 0.0
        elif angular:
            ref = self.compiler.angle(ref)
        limits = None if cls.floating else joint_limits(attrs, self.compiler, where, angular)
        extra = {k: v for k, v in attrs.items() if k not in _JOINT_OWN}
        if angular and cls.ndof == 1 and "springref" in extra and self.compiler.degree:
            springref = parse_floats(extra["springref"], 1, "springref", where)[0]
            extra["springref"] = fmt_float(self.compiler.angle(float(springref)))
        spec = JointSpec(
            name=item.name,
            type=cls.type_name,
            axis=axis,
            pos=item.pos,
            ref=ref,
            range=limits,
            attrs=extra,
        )
        if not cls.reads_element:  # a lazily registered type is then not imported
            return spec
        source = JointElement(
            MJCF, item.element, attrs, str(where.path), item.frame, self.compiler.degree
        )
        return cls.read_spec(spec, source)

    def _joint_specs(self) -> dict[str, tuple[_Body, JointSpec, Where]]:
        out = {}
        for body in self.bodies:
            body.specs = [self._joint_spec(body, item) for item in body.joints]
            for item, spec in zip(body.joints, body.specs, strict=True):
                out[spec.name] = (body, spec, item.where)
        return out

    def _equalities(self, element, path, joints) -> None:
        for child, child_path in self.source.children(element, path):
            if child.tag != "joint":
                continue
            own, default, where = self._resolve(child, child_path, None)
            attrs = {**default, **own}
            active = parse_bool(attrs.get("active", "true"), "active", where)
            if not active or "joint2" not in attrs:
                continue
            coef = parse_floats(attrs.get("polycoef", "0 1 0 0 0"), 5, "polycoef", where)
            if np.any(coef[2:] != 0):
                continue
            names = [attrs.get("joint1", ""), attrs["joint2"]]
            for name in names:
                if name not in joints:
                    raise where.error(
                        f"joint {name!r} does not exist; joints: " + ", ".join(joints),
                        ModelStructureError,
                    )
            follower, leader = joints[names[0]][1], joints[names[1]][1]
            for spec in (follower, leader):
                if (info := self.registry.info(spec.type)).ndof != 1 or info.floating:
                    raise where.error(
                        f"joint {names[0]!r} cannot follow {names[1]!r}: {spec.name!r} is a "
                        f"{spec.type} joint; a joint coupling needs one-DOF joints",
                        ModelStructureError,
                    )
            if follower.mimic is not None:
                raise where.error(f"joint {names[0]!r} is coupled twice", ModelStructureError)
            offset = follower.ref + coef[0] - coef[1] * leader.ref
            follower.mimic = MimicSpec(names[1], multiplier=float(coef[1]), offset=float(offset))

    # --- output ------------------------------------------------------------------------------

    def _spec(self, root: etree._Element) -> ModelSpec:
        frames = []
        site_id = 0
        for body in self.bodies:
            if body.id > 0:
                parent = self.bodies[body.parent].name if body.parent else None
                frames.append(
                    FrameSpec(
                        name=body.name,
                        parent=parent,
                        pos=body.pos,
                        quat=body.quat,
                        joints=body.specs,
                        kind="body",
                        attrs={**body.attrs, MJCF_ID: body.id},
                    )
                )
            parent = body.name if body.id > 0 else None
            for site in body.sites:
                extra = {k: v for k, v in site.attrs.items() if k not in _SITE_OWN}
                attrs = {MJCF_SITE: extra, MJCF_ID: site_id}
                site_id += 1
                if site.xml_name is not None:
                    attrs[MJCF_NAME] = site.xml_name
                frames.append(
                    FrameSpec(
                        name=site.name,
                        parent=parent,
                        pos=site.pos,
                        quat=site.quat,
                        kind="site",
                        attrs=attrs,
                    )
                )
        name = root.get("model") or self.path.stem
        return ModelSpec(name=name, frames=frames, source=str(self.path))
