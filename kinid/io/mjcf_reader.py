"""Read MJCF (MuJoCo XML) into a :class:`kinid.spec.ModelSpec`, matching ``mj_kinematics``.

The file is parsed with lxml, not with MuJoCo, so kinematic-only files (no masses) load.
Supported: ``<compiler angle eulerseq autolimits>``, every orientation attribute, ``<default>``
classes with ``class``/``childclass``, nested ``<frame>`` elements, ``<include>``, sites, hinge /
slide / ball / free joints (and joint types of plugins, by their ``mjcf_types``), several joints per
body, and ``<equality><joint>`` couplings. Geoms and inertials are kept for the writer only.

Frames of the spec, in order: the world body's sites (parent None), then every body in MuJoCo's
order (depth-first pre-order, world = id 0) each followed by its sites (``kind="site"``). The
world body itself is not a frame.

Names: an unnamed body is called ``body_<id>`` with MuJoCo's body id (first body = 1), an unnamed
joint ``joint_<id>`` and an unnamed site ``site_<id>`` with MuJoCo's joint / site ids (0-based,
in body order, world sites first); should such a name be taken, ``_2``, ``_3``... is appended.
Bodies and sites share kinid's frame namespace, so a site named like a body is refused.

Units: with ``angle="degree"`` (MuJoCo's default) hinge ``ref``/``range``/``springref`` and ball
``range`` are converted to radians. Plugin joint types get ``ref``/``range`` as written.

``<equality><joint joint1="A" joint2="B" polycoef="c0 c1 0 0 0">`` (active, linear) makes A a
mimic of B: MuJoCo's ``qA - refA = c0 + c1 (qB - refB)`` becomes ``qA = c1 qB + (refA + c0 -
c1 refB)``. kinid enforces it kinematically; ``mj_kinematics`` does not (MuJoCo enforces it as a
constraint during simulation), so compare against MuJoCo with q that satisfy it. Other equality
constraints are ignored.

Kept for the writer: ``FrameSpec.attrs["mjcf_inertial"]`` (the ``<inertial>`` attributes, a
rotation as ``quat``), ``FrameSpec.attrs["mjcf_geoms"]`` (geom attributes after defaults, without
``class``, ``pos``/``quat`` or ``fromto`` in the body frame) and ``JointSpec.attrs`` (the other
joint attributes after defaults).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from kinid.errors import ModelFileError, ModelStructureError
from kinid.io.fmt import fmt_float, fmt_vec
from kinid.io.mjcf_defaults import DefaultClasses, MjcfSource
from kinid.io.mjcf_orientation import (
    ORIENTATION_ATTRS,
    Compiler,
    Where,
    compose,
    orientation,
    parse_floats,
    rotate,
    z_to_quat,
)
from kinid.spec import FrameSpec, JointSpec, MimicSpec, ModelSpec

__all__ = ["read_mjcf", "MJCF_GEOMS", "MJCF_INERTIAL", "MJCF_BODY"]

MJCF_GEOMS = "mjcf_geoms"
"""``FrameSpec.attrs`` key: list of geom attribute dicts in the body frame."""
MJCF_INERTIAL = "mjcf_inertial"
"""``FrameSpec.attrs`` key: the body's ``<inertial>`` attributes."""
MJCF_BODY = "mjcf_body"
"""``FrameSpec.attrs`` key: other ``<body>`` attributes (``mocap``, ``gravcomp``...)."""

_JOINT_OWN = {"name", "type", "pos", "axis", "ref", "range", "limited", "class"}
_BODY_OWN = {"name", "pos", "childclass", *ORIENTATION_ATTRS}
_UNSUPPORTED = {"replicate", "attach", "composite", "flexcomp"}
_IDENTITY = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))


@dataclass
class _Item:
    """A joint or site read from the file, placed in its body's frame."""

    attrs: dict[str, str]
    where: Where
    pos: np.ndarray
    quat: np.ndarray
    axis: np.ndarray | None = None
    name: str = ""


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
        ModelStructureError: No ``<worldbody>``, a wrong root element, duplicate names, an unknown
            default class, a misplaced free joint, a bad include.
        UnknownNameError: A joint type that no plugin reads from MJCF.
    """
    return _Reader(Path(path)).read()


class _Reader:
    def __init__(self, path: Path) -> None:
        from kinid.plugins import joint_types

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
                self._compiler(element, path)
        for element, path in sections:
            if element.tag == "default":
                self.defaults.add_section(element, path, self.source)
        worlds = [(el, p) for el, p in sections if el.tag == "worldbody"]
        if not worlds:
            raise ModelStructureError("no <worldbody> element", path=self.path, element="<mujoco>")
        world = _Body(0, None, "world", self.where(worlds[0][0], worlds[0][1]), *_IDENTITY)
        self.bodies.append(world)
        pending: list[tuple[etree._Element, Path, np.ndarray, np.ndarray, str | None]] = []
        for element, path in worlds:
            self._content(world, element, path, _IDENTITY, None, pending)
        self._bodies(pending, world)
        self._name_all()
        joints = self._joint_specs()
        for element, path in sections:
            if element.tag == "equality":
                self._equalities(element, path, joints)
        return self._spec(root, joints)

    def _compiler(self, element: etree._Element, path: Path) -> None:
        where = self.where(element, path)
        degree, seq, auto = self.compiler.degree, self.compiler.eulerseq, self.compiler.autolimits
        angle = element.get("angle")
        if angle is not None:
            if angle not in ("degree", "radian"):
                raise where.error(f"angle={angle!r}; expected 'degree' or 'radian'")
            degree = angle == "degree"
        seq = element.get("eulerseq", seq)
        if len(seq) != 3 or any(c not in "xyzXYZ" for c in seq):
            raise where.error(f"eulerseq={seq!r}; expected three letters of x, y, z, X, Y, Z")
        if "autolimits" in element.attrib:
            auto = _bool(element.get("autolimits"), "autolimits", where)
        self.compiler = Compiler(degree, seq, auto)

    # --- bodies ------------------------------------------------------------------------------

    def _resolve(self, element, path, childclass: str | None) -> tuple[dict, dict, Where]:
        """Own attributes (without ``class``), class defaults, and location of an element."""
        where = self.where(element, path)
        own = dict(element.attrib)
        name = own.pop("class", None)
        cls = self.defaults.check(name, where) if name else (childclass or self.defaults.root)
        return own, self.defaults.attrs(element.tag, cls), where

    def _content(self, body: _Body, element, path, frame, childclass, pending) -> None:
        """Read the children of a body/frame/worldbody into ``body``; child bodies go to ``pending``."""
        for child, child_path in self.source.children(element, path):
            tag = child.tag
            if tag in ("body", "frame"):
                where = self.where(child, child_path)
                own = dict(child.attrib)
                quat = orientation(own, self.compiler, where)
                pos = parse_floats(own.get("pos", "0 0 0"), 3, "pos", where)
                pose = compose(*frame, pos, _IDENTITY[1] if quat is None else quat)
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
                pos, quat = self._placement(own, default, where, frame)
                body.sites.append(_Item({**default, **own}, where, pos, quat))
            elif tag == "geom" and body.id > 0:
                own, default, where = self._resolve(child, child_path, childclass)
                body.attrs.setdefault(MJCF_GEOMS, []).append(self._geom(own, default, where, frame))
            elif tag == "inertial" and body.id > 0:
                body.attrs[MJCF_INERTIAL] = self._inertial(child, child_path, frame)
            elif tag in _UNSUPPORTED:
                raise self.where(child, child_path).error(
                    f"<{tag}> is not supported by kinid's MJCF reader; expand it first "
                    "(e.g. save the model from MuJoCo with mj_saveLastXML)"
                )

    def _bodies(self, pending, parent: _Body) -> None:
        for element, path, pos, quat, childclass in pending:
            where = self.where(element, path)
            body = _Body(len(self.bodies), parent.id, element.get("name"), where, pos, quat)
            extra = {k: v for k, v in element.attrib.items() if k not in _BODY_OWN}
            if extra:
                body.attrs[MJCF_BODY] = extra
            self.bodies.append(body)
            inner: list = []
            self._content(body, element, path, _IDENTITY, childclass, inner)
            self._bodies(inner, body)

    def _placement(self, own, default, where, frame) -> tuple[np.ndarray, np.ndarray]:
        """Pose of a site or geom in its body's frame."""
        merged = {**default, **own}
        if "fromto" in merged:
            ends = parse_floats(merged["fromto"], 6, "fromto", where)
            if np.linalg.norm(ends[3:] - ends[:3]) < 1e-14:
                raise where.error("attribute fromto has zero length")
            pos, quat = (ends[:3] + ends[3:]) / 2, z_to_quat(ends[3:] - ends[:3])
        else:
            pos = parse_floats(merged.get("pos", "0 0 0"), 3, "pos", where)
            quat = orientation(own, self.compiler, where, fallback=default)
            quat = _IDENTITY[1] if quat is None else quat
        return compose(*frame, pos, quat)

    def _geom(self, own, default, where, frame) -> dict[str, str]:
        merged = {**default, **own}
        pos, quat = self._placement(own, default, where, frame)
        out = {k: v for k, v in merged.items() if k not in ("pos", "fromto", *ORIENTATION_ATTRS)}
        if "fromto" in merged:
            ends = parse_floats(merged["fromto"], 6, "fromto", where)
            ends = np.concatenate([compose(*frame, e, _IDENTITY[1])[0] for e in (ends[:3], ends[3:])])
            out["fromto"] = fmt_vec(ends)
        else:
            out["pos"], out["quat"] = fmt_vec(pos), fmt_vec(quat)
        return out

    def _inertial(self, element, path, frame) -> dict[str, str]:
        where = self.where(element, path)
        own = dict(element.attrib)
        out = {k: v for k, v in own.items() if k not in ("pos", *ORIENTATION_ATTRS)}
        pos = parse_floats(own.get("pos", "0 0 0"), 3, "pos", where)
        quat = orientation(own, self.compiler, where)
        pos, quat = compose(*frame, pos, _IDENTITY[1] if quat is None else quat)
        out["pos"] = fmt_vec(pos)
        if "fullinertia" not in own:
            out["quat"] = fmt_vec(quat)
        return out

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
        body.joints.append(_Item(attrs, where, frame[0] + rotate(frame[1], pos), frame[1], axis))

    def _joint_spec(self, body: _Body, item: _Item) -> JointSpec:
        attrs, where = item.attrs, item.where
        mjcf_type = attrs.get("type", "hinge")
        cls = self.registry.for_format("mjcf_types", mjcf_type, context=where.context())
        if cls.floating and (body.parent != 0 or len(body.joints) != 1):
            raise where.error(
                f"a {mjcf_type} joint must be the only joint of a top-level body (a child of "
                "<worldbody>)", ModelStructureError
            )
        axis = item.axis
        angular = mjcf_type in ("hinge", "ball")
        if mjcf_type not in ("ball", "free"):
            if np.linalg.norm(axis) < 1e-14:
                raise where.error("attribute axis has zero length")
            axis = axis / np.linalg.norm(axis)
        axis = rotate(item.quat, axis)
        ref = float(parse_floats(attrs.get("ref", "0"), 1, "ref", where)[0])
        if mjcf_type == "hinge":
            ref = self.compiler.angle(ref)
        limits = None if cls.floating else self._limits(attrs, where, angular)
        extra = {k: v for k, v in attrs.items() if k not in _JOINT_OWN}
        if mjcf_type == "hinge" and "springref" in extra and self.compiler.degree:
            springref = parse_floats(extra["springref"], 1, "springref", where)[0]
            extra["springref"] = fmt_float(self.compiler.angle(float(springref)))
        spec = JointSpec(name=item.name, type=cls.type_name, axis=axis, pos=item.pos, ref=ref,
                         range=limits, attrs=extra)
        return cls.read_spec(spec, attrs)

    def _limits(self, attrs, where: Where, angular: bool) -> tuple[float, float] | None:
        limited = attrs.get("limited", "auto")
        if limited not in ("true", "false", "auto"):
            raise where.error(f"limited={limited!r}; expected 'true', 'false' or 'auto'")
        if limited == "auto":
            if "range" in attrs and not self.compiler.autolimits:
                raise where.error(
                    "joint has range but not limited; set <compiler autolimits=\"true\"> or "
                    "limited=\"true\"/\"false\""
                )
            limited = "true" if "range" in attrs else "false"
        if limited == "false":
            return None
        lo, hi = parse_floats(attrs.get("range", "0 0"), 2, "range", where)
        if not lo < hi:
            raise where.error(f"limited joint needs range[0] < range[1]; got {lo} {hi}")
        if angular:
            lo, hi = self.compiler.angle(float(lo)), self.compiler.angle(float(hi))
        return float(lo), float(hi)

    def _joint_specs(self) -> dict[str, tuple[_Body, JointSpec, Where]]:
        out = {}
        for body in self.bodies:
            body.specs = [self._joint_spec(body, item) for item in body.joints]
            for item, spec in zip(body.joints, body.specs):
                out[spec.name] = (body, spec, item.where)
        return out

    def _equalities(self, element, path, joints) -> None:
        for child, child_path in self.source.children(element, path):
            if child.tag != "joint":
                continue
            own, default, where = self._resolve(child, child_path, None)
            attrs = {**default, **own}
            if not _bool(attrs.get("active", "true"), "active", where) or "joint2" not in attrs:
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
            if follower.mimic is not None:
                raise where.error(f"joint {names[0]!r} is coupled twice", ModelStructureError)
            offset = follower.ref + coef[0] - coef[1] * leader.ref
            follower.mimic = MimicSpec(leader=names[1], multiplier=float(coef[1]), offset=float(offset))

    # --- names and output --------------------------------------------------------------------

    def _name_all(self) -> None:
        sites = [s for b in self.bodies for s in b.sites]
        joints = [j for b in self.bodies for j in b.joints]
        frame_names: dict[str, str] = {}  # name -> kind, across bodies and sites
        for kind, items in (("body", self.bodies[1:]), ("site", sites)):
            for item in items:
                name = item.explicit if kind == "body" else item.attrs.get("name")
                if name is None:
                    continue
                if name in frame_names:
                    other = frame_names[name]
                    note = "" if other == kind else " (kinid keeps bodies and sites in one namespace)"
                    raise item.where.error(f"duplicate name {name!r}: a {other} has it{note}",
                                           ModelStructureError)
                frame_names[name] = kind
                item.name = name
        joint_names: set[str] = set()
        for item in joints:
            name = item.attrs.get("name")
            if name is not None:
                if name in joint_names:
                    raise item.where.error(f"duplicate joint name {name!r}", ModelStructureError)
                joint_names.add(name)
                item.name = name
        taken = set(frame_names)
        for prefix, items, names in (("body", self.bodies[1:], taken), ("site", sites, taken),
                                     ("joint", joints, joint_names)):
            for index, item in enumerate(items, start=1 if prefix == "body" else 0):
                if not item.name:
                    item.name = _fresh(f"{prefix}_{index}", names)
                    names.add(item.name)
        self.bodies[0].name = "world"

    def _spec(self, root: etree._Element, joints) -> ModelSpec:
        frames = []
        for body in self.bodies:
            if body.id > 0:
                parent = self.bodies[body.parent].name if body.parent else None
                frames.append(FrameSpec(name=body.name, parent=parent, pos=body.pos, quat=body.quat,
                                        joints=body.specs, kind="body", attrs=body.attrs))
            parent = body.name if body.id > 0 else None
            for site in body.sites:
                frames.append(FrameSpec(name=site.name, parent=parent, pos=site.pos, quat=site.quat,
                                        kind="site"))
        name = root.get("model") or self.path.stem
        return ModelSpec(name=name, frames=frames, source=str(self.path))


def _fresh(name: str, taken: set[str]) -> str:
    if name not in taken:
        return name
    k = 2
    while f"{name}_{k}" in taken:
        k += 1
    return f"{name}_{k}"


def _bool(text: str | None, name: str, where: Where) -> bool:
    if text not in ("true", "false"):
        raise where.error(f"{name}={text!r}; expected 'true' or 'false'")
    return text == "true"
