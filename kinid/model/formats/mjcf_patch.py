"""MJCF export as an edit of the model's own file: only the identified quantities change.

When a model was read from an MJCF file that MuJoCo compiles, :func:`patched_mjcf` writes that
file back with the identified geometry put into it, so that everything kinid does not model
(assets, meshes, materials, geoms, inertials, actuators, sensors, tendons, equality constraints,
contact pairs, keyframes, options, default classes) survives and the export simulates like the
original apart from the identified kinematics. The edits:

- ``<include>`` elements are replaced by the files they include (the export is one file). Written
  into another folder than the source's, the asset directories (``<compiler meshdir texturedir
  assetdir>``) become absolute paths, so meshes and textures are found wherever the export is
  (also once a run's staging folder is renamed into place); next to its source they are kept.
- A body or site whose pose changed gets ``pos`` and ``quat`` (its other rotation attributes are
  removed), expressed in its enclosing ``<frame>`` elements; a site placed by its own ``fromto``
  loses it and keeps the length it gave in ``size`` (a ``fromto`` cannot express a twist).
- A joint whose ``pos``, ``axis``, ``ref`` or ``range`` changed gets those attributes (angles in
  the file's ``<compiler angle>`` unit). An ``<equality><joint>`` between joints whose ``ref``
  changed gets the ``polycoef`` that keeps the coupling.
- A tracker added by kinid becomes a ``<site>`` of its body, appended after the body's own
  sites; when trackers are added, unnamed sites get the names kinid read them by, so that every
  site keeps its name.
- Nothing else changes: an element whose values did not change is left as it was.

:func:`patched_mjcf` returns None, and the caller writes the model from scratch
(:mod:`kinid.model.formats.mjcf_writer`), when the model has no MJCF source, the source no
longer reads as the model's frames and joints, or MuJoCo does not compile the source.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from lxml import etree

from kinid.errors import KinidError
from kinid.formatting import fmt_float, fmt_vec
from kinid.geometry import matrix_pos_quat, pose_matrix
from kinid.model.formats.mjcf_defaults import MjcfSource, describe
from kinid.model.formats.mjcf_orientation import (
    IDENTITY,
    ORIENTATION_ATTRS,
    Compiler,
    Where,
    orientation,
    parse_floats,
)
from kinid.model.formats.mjcf_reader import MJCF_NAME, MJCF_SITE, read_mjcf
from kinid.model.spec import FrameSpec, JointSpec, ModelSpec

__all__ = ["patched_mjcf"]

_SAME = 1e-15  # relative change below which a value is left as written
_PATCHED_TYPES = {"revolute", "prismatic", "ball", "free", "fixed"}
_ASSET_DIRS = {"mesh": "meshdir", "hfield": "meshdir", "skin": "meshdir", "texture": "texturedir"}
_SITE_KINDS = ("site", "tracker")


class _Unpatchable(Exception):
    """The source cannot be edited into the model; the model is written from scratch."""


def patched_mjcf(model, out: str | Path) -> etree._Element | None:
    """The model's source MJCF with its current geometry written in, or None (see the module).

    Args:
        model: A :class:`kinid.KinematicModel` read from an MJCF file.
        out: The file the export goes to (asset directories become absolute paths unless it is in
            the source's folder).
    """
    source = Path(model.source) if model.source else None
    if source is None or source.suffix.lower() not in (".xml", ".mjcf") or not source.is_file():
        return None
    try:
        return _Patch(model, source, Path(out)).run()
    except (_Unpatchable, KinidError, OSError, KeyError, IndexError, ValueError):
        return None  # written from scratch instead (physics of the source not kept)


def _same(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= _SAME * (1 + np.abs(b))))


class _Patch:
    def __init__(self, model, source: Path, out: Path) -> None:
        self.model = model
        self.source = source
        self.out = out
        self.files = MjcfSource(source)
        self.compiler = Compiler()
        self.bodies: list[etree._Element] = []  # by MuJoCo body id - 1
        self.body_frames: list[np.ndarray] = []  # each body's enclosing <frame>s in its parent
        self.sites: list[tuple[etree._Element, np.ndarray]] = []  # by site id: (element, frame)
        self.joints: list[tuple[etree._Element, np.ndarray]] = []  # by joint order

    def run(self) -> etree._Element:
        _compiles(self.source)
        original = read_mjcf(self.source)
        current = self.model.to_spec()
        root = self._expand(self.files.root, self.source)
        compilers = [el for el in root if el.tag == "compiler"]
        for element in compilers:
            self.compiler = self.compiler.updated(dict(element.attrib), self._where(element))
        self._walk(root)
        self._check_structure(original, current)
        originals = {f.name: f for f in original.frames}
        body_elements = {}
        for frame in current.frames:
            if frame.kind == "body":
                index = originals[frame.name].attrs["mjcf_id"] - 1
                body_elements[frame.name] = self.bodies[index]
                self._pose(self.bodies[index], self.body_frames[index], frame, originals)
            elif frame.kind == "site":
                element, enclosing = self.sites[originals[frame.name].attrs["mjcf_id"]]
                self._pose(element, enclosing, frame, originals)
        old_joints = {j.name: j for _f, j in original.joints()}
        for (element, enclosing), (_frame, joint) in zip(
            self.joints, current.joints(), strict=True
        ):
            self._joint(element, enclosing, joint, old_joints[joint.name])
        self._equalities(root, current, old_joints)
        self._trackers(root, current, body_elements, original)
        self._asset_dirs(root, compilers)
        return root

    # --- reading the source ------------------------------------------------------------------

    def _where(self, element) -> Where:
        return Where(self.source, describe(element), None)

    def _expand(self, element, path: Path) -> etree._Element:
        """A copy of ``element`` with every ``<include>`` below it replaced by its content."""
        copy = etree.Element(element.tag, dict(element.attrib))
        copy.text, copy.tail = element.text, element.tail
        for child, child_path in self.files.children(element, path):
            copy.append(self._expand(child, child_path))
        return copy

    def _walk(self, root) -> None:
        worlds = [el for el in root if el.tag == "worldbody"]
        pending: list = []
        world_sites: list = []
        for world in worlds:
            self._content(world, np.eye(4), pending, world_sites)
        self.sites.extend(world_sites)
        self._bodies(pending)

    def _content(self, element, enclosing: np.ndarray, pending: list, sites: list) -> None:
        for child in element:
            if not isinstance(child.tag, str):
                continue
            if child.tag == "body":
                pending.append((child, enclosing))
            elif child.tag == "frame":
                inner = enclosing @ self._own_pose(child)
                self._content(child, inner, pending, sites)
            elif child.tag in ("joint", "freejoint"):
                self.joints.append((child, enclosing))
            elif child.tag == "site":
                sites.append((child, enclosing))

    def _bodies(self, pending: list) -> None:
        for element, enclosing in pending:
            self.bodies.append(element)
            self.body_frames.append(enclosing)
            inner: list = []
            sites: list = []
            self._content(element, np.eye(4), inner, sites)
            self.sites.extend(sites)
            self._bodies(inner)

    def _own_pose(self, element) -> np.ndarray:
        where = self._where(element)
        own = dict(element.attrib)
        quat = orientation(own, self.compiler, where)
        pos = parse_floats(own.get("pos", "0 0 0"), 3, "pos", where)
        return pose_matrix(pos, IDENTITY[1] if quat is None else quat)

    def _check_structure(self, original: ModelSpec, current: ModelSpec) -> None:
        names = [f.name for f in current.frames if f.kind != "tracker"]
        if names != [f.name for f in original.frames]:
            raise _Unpatchable("the model's frames are not the source's")
        bodies = sum(f.kind == "body" for f in original.frames)
        sites = sum(f.kind == "site" for f in original.frames)
        if (bodies, sites) != (len(self.bodies), len(self.sites)):
            raise _Unpatchable("the source's elements do not match its frames")
        old = [(j.name, j.type) for _f, j in original.joints()]
        if old != [(j.name, j.type) for _f, j in current.joints()] or len(old) != len(self.joints):
            raise _Unpatchable("the model's joints are not the source's")

    # --- edits -------------------------------------------------------------------------------

    def _pose(self, element, enclosing, frame: FrameSpec, originals: dict) -> None:
        old = originals[frame.name]
        if _same(frame.pos, old.pos) and (
            _same(frame.quat, old.quat) or _same(frame.quat, -old.quat)
        ):
            return
        local = np.linalg.inv(enclosing) @ pose_matrix(frame.pos, frame.quat)
        pos, quat = matrix_pos_quat(local)
        if element.tag == "site" and "fromto" in element.attrib:
            self._replace_fromto(element, frame)
        for name in ORIENTATION_ATTRS:
            element.attrib.pop(name, None)
        element.set("pos", fmt_vec(pos))
        element.set("quat", fmt_vec(quat))

    def _replace_fromto(self, element, frame: FrameSpec) -> None:
        """Drop a site's ``fromto``, keeping the length it gave in ``size`` (as MuJoCo does)."""
        where = self._where(element)
        ends = parse_floats(element.attrib.pop("fromto"), 6, "fromto", where)
        attrs = frame.attrs.get(MJCF_SITE, {})
        kind = element.get("type", attrs.get("type", "sphere"))
        size = list(
            parse_floats(element.get("size", attrs.get("size", "0.005")), None, "size", where)
        )
        slot = {"capsule": 1, "cylinder": 1, "box": 2, "ellipsoid": 2}.get(kind)
        if slot is not None:
            size += [size[-1]] * (slot + 1 - len(size))
            size[slot] = float(np.linalg.norm(ends[3:] - ends[:3])) / 2
            element.set("size", fmt_vec(size))

    def _joint(self, element, enclosing, joint: JointSpec, old: JointSpec) -> None:
        changed = {
            "pos": not _same(joint.pos, old.pos),
            "axis": not _same(joint.axis, old.axis),
            "ref": not _same(joint.ref, old.ref),
            "range": (joint.range is None) != (old.range is None)
            or (joint.range is not None and not _same(joint.range, old.range)),
        }
        if not any(changed.values()):
            return
        if joint.type not in _PATCHED_TYPES or element.tag == "freejoint":
            raise _Unpatchable(f"joint {joint.name!r} of type {joint.type} changed")
        inverse = np.linalg.inv(enclosing)
        if changed["pos"]:
            element.set("pos", fmt_vec(inverse[:3, :3] @ joint.pos + inverse[:3, 3]))
        if changed["axis"] and joint.type in ("revolute", "prismatic"):
            element.set("axis", fmt_vec(inverse[:3, :3] @ joint.axis))
        angular = joint.type in ("revolute", "ball")  # as the reader converts them
        if changed["ref"] and joint.type in ("revolute", "prismatic"):
            element.set("ref", fmt_float(self._angle(joint.ref, angular)))
        if changed["range"]:
            if joint.range is None:
                element.set("limited", "false")
            else:
                element.set("limited", "true")
                element.set("range", fmt_vec([self._angle(v, angular) for v in joint.range]))

    def _angle(self, value: float, angular: bool) -> float:
        return float(np.degrees(value)) if angular and self.compiler.degree else value

    def _equalities(self, root, current: ModelSpec, old_joints: dict) -> None:
        joints = {j.name: j for _f, j in current.joints()}
        if all(_same(joints[n].ref, old_joints[n].ref) for n in joints):
            return
        for section in (el for el in root if el.tag == "equality"):
            for element in section:
                follower = joints.get(element.get("joint1", ""))
                if element.tag != "joint" or follower is None or follower.mimic is None:
                    continue
                leader = joints[follower.mimic.leader]
                if _same(follower.ref, old_joints[follower.name].ref) and _same(
                    leader.ref, old_joints[leader.name].ref
                ):
                    continue
                gain, offset = follower.mimic.multiplier, follower.mimic.offset
                c0 = gain * leader.ref + offset - follower.ref
                element.set("polycoef", fmt_vec((c0, gain, 0.0, 0.0, 0.0)))

    def _trackers(self, root, current: ModelSpec, body_elements: dict, original) -> None:
        trackers = [f for f in current.frames if f.kind == "tracker"]
        if not trackers:
            return
        frames = {f.name: f for f in current.frames}
        for frame in original.frames:  # every site keeps its name once ids shift
            if frame.kind == "site" and MJCF_NAME not in frame.attrs:
                element, _enclosing = self.sites[frame.attrs["mjcf_id"]]
                element.set("name", frame.name)
        taken = {f.attrs.get(MJCF_NAME, f.name) for f in original.frames if f.kind == "site"}
        for tracker in trackers:
            pose, parent = pose_matrix(tracker.pos, tracker.quat), frames.get(tracker.parent)
            while parent is not None and parent.kind in _SITE_KINDS:
                pose = pose_matrix(parent.pos, parent.quat) @ pose
                parent = frames.get(parent.parent)
            if (parent is not None and parent.kind != "body") or tracker.name in taken:
                raise _Unpatchable(f"tracker {tracker.name!r} cannot be a site")
            holder = body_elements[parent.name] if parent is not None else _worldbody(root)
            pos, quat = matrix_pos_quat(pose)
            site = etree.SubElement(holder, "site", name=tracker.name, pos=fmt_vec(pos))
            site.set("quat", fmt_vec(quat))
            taken.add(tracker.name)

    def _asset_dirs(self, root, compilers: list) -> None:
        """Make asset paths resolve from the export's folder as they did from the source's."""
        uses = {  # textures may give only fileright, fileleft... (a cube)
            _ASSET_DIRS[el.tag]
            for el in root.iter()
            if el.tag in _ASSET_DIRS and any(key.startswith("file") for key in el.attrib)
        }
        if not uses:
            return
        merged: dict[str, str] = {}
        for element in compilers:
            merged.update(element.attrib)
        if not compilers:
            compilers = [etree.Element("compiler")]
            root.insert(0, compilers[0])
        here, there = self.source.parent.resolve(), self.out.parent.resolve()
        if here == there:
            return  # resolved from the same folder: left as written
        for key in ("meshdir", "texturedir"):
            given = merged.get(key, merged.get("assetdir", ""))
            value = str(Path(given) if os.path.isabs(given) else (here / given).resolve())
            for element in compilers:
                element.attrib.pop(key, None)
            compilers[0].set(key, value)
        for element in compilers:
            element.attrib.pop("assetdir", None)


def _worldbody(root) -> etree._Element:
    worlds = [el for el in root if el.tag == "worldbody"]
    return worlds[0] if worlds else etree.SubElement(root, "worldbody")


def _compiles(path: Path) -> None:
    from kinid.model.consumers import compile_quietly

    try:
        compile_quietly(path)
    except Exception as exc:  # noqa: BLE001 - any refusal means: write from scratch
        raise _Unpatchable(f"MuJoCo does not compile the source: {exc}") from None
