"""What a model's file draws: URDF ``<visual>`` and MJCF ``<geom>`` shapes and meshes.

:func:`read_visuals` returns, per body, primitive shapes (box, sphere, cylinder, capsule) and
meshes (STL, OBJ, DAE through trimesh, which yourdfpy brings), each with its pose in the body's
frame. ``package://NAME/...`` is looked for in ``NAME`` folders above the model's file, then in
``ROS_PACKAGE_PATH``. Meshes that cannot be found or read are listed, never fatal: the viewer
then draws the body as a frame. Meshes larger than ``max_triangles`` in all are left out too
(named as such), so a report stays small.
"""

from __future__ import annotations

import base64
import math
import os
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

__all__ = ["read_visuals", "resolve_mesh"]


def _floats(text: str | None, default: list[float]) -> list[float]:
    if not text:
        return list(default)
    try:
        return [float(v) for v in text.split()]
    except ValueError:
        return list(default)


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _pose(rot: np.ndarray, pos: list[float]) -> list[float]:
    return np.concatenate([rot, np.asarray(pos, float)[:3, None]], 1).reshape(-1).tolist()


def resolve_mesh(filename: str, model_path: Path) -> Path | None:
    """The file a mesh reference names (``package://``, ``file://``, relative), or None."""
    folder = model_path.parent
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        roots = [p for p in (folder, *folder.parents) if p.name == package]
        roots += [p / package for p in (folder, *folder.parents)]
        for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
            if entry:
                roots += [Path(entry) / package, Path(entry)]
        for root in roots:
            if (root / rest).is_file():
                return root / rest
        return None
    path = Path(filename)
    path = path if path.is_absolute() else folder / path
    return path if path.is_file() else None


def _load_mesh(path: Path, scale: list[float]) -> tuple[np.ndarray, np.ndarray]:
    import trimesh  # imported only for a model with meshes

    mesh = trimesh.load(str(path), force="mesh", process=False)
    vertices = np.asarray(mesh.vertices, float) * np.asarray((scale + [1.0, 1.0, 1.0])[:3])
    return vertices, np.asarray(mesh.faces, dtype=np.uint32)


class _Collector:
    def __init__(self, model_path: Path, max_triangles: int) -> None:
        self.model_path = model_path
        self.budget = max_triangles
        self.visuals: list[dict] = []
        self.meshes: list[dict] = []
        self.missing: list[str] = []
        self._mesh_ids: dict[tuple, int] = {}

    def add(self, body: str, kind: str, size: list[float], pose: list[float], rgba) -> None:
        self.visuals.append(
            {"body": body, "type": kind, "size": size, "pose": pose, "rgba": rgba or None}
        )

    def add_mesh(self, body: str, filename: str, scale: list[float], pose, rgba) -> None:
        key = (filename, tuple(scale))
        if key not in self._mesh_ids:
            path = resolve_mesh(filename, self.model_path)
            if path is None:
                self.missing.append(f"{filename} (not found)")
                return
            try:
                vertices, faces = _load_mesh(path, scale)
            except Exception as exc:  # noqa: BLE001 - any unreadable mesh: draw a frame instead
                self.missing.append(f"{filename} (unreadable: {type(exc).__name__})")
                return
            if len(faces) > self.budget:
                self.missing.append(f"{filename} (left out: over the triangle budget)")
                return
            self.budget -= len(faces)
            self._mesh_ids[key] = len(self.meshes)
            self.meshes.append(
                {
                    "file": Path(filename).name,
                    "positions": base64.b64encode(vertices.astype("<f4").tobytes()).decode(),
                    "indices": base64.b64encode(faces.astype("<u4").tobytes()).decode(),
                }
            )
        self.visuals.append(
            {
                "body": body,
                "type": "mesh",
                "mesh": self._mesh_ids[key],
                "pose": pose,
                "rgba": rgba or None,
            }
        )


def _urdf(root, out: _Collector) -> None:
    colours = {}
    for material in root.iter("material"):
        colour = material.find("color")
        if material.get("name") and colour is not None:
            colours[material.get("name")] = _floats(colour.get("rgba"), [0.7, 0.7, 0.7, 1])
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            origin = visual.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, [0, 0, 0])
            rpy = _floats(origin.get("rpy") if origin is not None else None, [0, 0, 0])
            pose = _pose(_rpy_matrix(*(rpy + [0, 0, 0])[:3]), xyz)
            material = visual.find("material")
            rgba = None
            if material is not None:
                colour = material.find("color")
                rgba = _floats(colour.get("rgba"), [0.7] * 4) if colour is not None else None
                rgba = rgba or colours.get(material.get("name"))
            geometry = visual.find("geometry")
            shape = list(geometry)[0] if geometry is not None and len(geometry) else None
            if shape is None:
                continue
            name = link.get("name")
            if shape.tag == "mesh":
                scale = _floats(shape.get("scale"), [1, 1, 1])
                out.add_mesh(name, shape.get("filename", ""), scale, pose, rgba)
            elif shape.tag == "box":
                out.add(
                    name, "box", [v / 2 for v in _floats(shape.get("size"), [0, 0, 0])], pose, rgba
                )
            elif shape.tag == "sphere":
                out.add(name, "sphere", [float(shape.get("radius", 0))], pose, rgba)
            elif shape.tag in ("cylinder", "capsule"):
                size = [float(shape.get("radius", 0)), float(shape.get("length", 0)) / 2]
                out.add(name, shape.tag, size, pose, rgba)


def _mjcf(root, out: _Collector) -> None:
    compiler = root.find("compiler")
    meshdir = compiler.get("meshdir", "") if compiler is not None else ""
    meshes = {}
    for mesh in root.iter("mesh"):
        if mesh.get("file"):
            name = mesh.get("name") or Path(mesh.get("file")).stem
            meshes[name] = (
                str(Path(meshdir) / mesh.get("file")),
                _floats(mesh.get("scale"), [1, 1, 1]),
            )
    for body in root.iter("body"):
        name = body.get("name")
        for geom in body.findall("geom"):
            _mjcf_geom(name, geom, meshes, out)
    world = root.find("worldbody")
    if world is not None:
        for geom in world.findall("geom"):
            if geom.get("type") != "plane":
                _mjcf_geom("world", geom, meshes, out)


def _mjcf_geom(body: str, geom, meshes: dict, out: _Collector) -> None:
    kind = geom.get("type", "mesh" if geom.get("mesh") else "sphere")
    pos = _floats(geom.get("pos"), [0, 0, 0])
    rot = _quat_matrix(*_floats(geom.get("quat"), [1, 0, 0, 0])[:4])
    size = _floats(geom.get("size"), [0.005, 0.005, 0.005])
    rgba = _floats(geom.get("rgba"), []) or None
    if geom.get("fromto") and kind in ("capsule", "cylinder", "box", "ellipsoid"):
        ends = np.asarray(_floats(geom.get("fromto"), [0] * 6)[:6]).reshape(2, 3)
        axis = ends[1] - ends[0]
        length = float(np.linalg.norm(axis))
        z = axis / length if length else np.array([0.0, 0.0, 1.0])
        helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        rot = np.stack([x, np.cross(z, x), z], 1)
        pos = ends.mean(0).tolist()
        size = [size[0], length / 2]
    pose = _pose(rot, pos)
    if kind == "mesh" and geom.get("mesh") in meshes:
        filename, scale = meshes[geom.get("mesh")]
        out.add_mesh(body, filename, scale, pose, rgba)
    elif kind in ("box", "sphere", "cylinder", "capsule", "ellipsoid"):
        out.add(body, "box" if kind == "ellipsoid" else kind, size, pose, rgba)


def read_visuals(model_path: str | Path | None, max_triangles: int = 200_000) -> dict:
    """The shapes and meshes ``model_path`` draws (a URDF or MJCF file).

    Returns:
        ``{"visuals": [...], "meshes": [...], "missing_meshes": [...]}``; empty lists for a
        file that cannot be read or has no visuals (a xacro file is not expanded here).
    """
    out = _Collector(Path(model_path or "."), max_triangles)
    if model_path is None or not Path(model_path).is_file():
        return {"visuals": [], "meshes": [], "missing_meshes": []}
    try:
        root = ElementTree.parse(model_path).getroot()
    except (ElementTree.ParseError, OSError):
        return {"visuals": [], "meshes": [], "missing_meshes": []}
    if root.tag == "robot":
        _urdf(root, out)
    elif root.tag == "mujoco":
        _mjcf(root, out)
    return {"visuals": out.visuals, "meshes": out.meshes, "missing_meshes": out.missing}
