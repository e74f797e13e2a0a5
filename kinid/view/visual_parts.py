"""What the visual readers share: poses, mesh files found and read, and the collector.

A visual is ``{"body", "type", "size", "pose", "rgba"}`` (``type`` one of box, sphere, cylinder,
capsule, ellipsoid, mesh; ``size`` MuJoCo's half sizes: box half extents, sphere radius,
cylinder and capsule radius and half length, ellipsoid semi-axes; ``pose`` the row-major
``[R | t]`` in the body's frame); a mesh is ``{"file", "positions", "indices"}`` (little-endian
``float32`` vertices and ``uint32`` triangles in base64) that mesh visuals name by index.
"""

from __future__ import annotations

import base64
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = [
    "VisualCollector",
    "floats",
    "pose_list",
    "quat_matrix",
    "resolve_mesh",
    "rpy_matrix",
]


def floats(text: str | None, default: list[float]) -> list[float]:
    """The numbers of an XML attribute, or ``default`` when it is absent or not numbers."""
    if not text:
        return list(default)
    try:
        return [float(v) for v in text.split()]
    except ValueError:
        return list(default)


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """The rotation of URDF's roll, pitch, yaw (fixed axes x, y, z)."""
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


def quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """The rotation of a quaternion ``(w, x, y, z)`` (normalised here)."""
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_list(rot: np.ndarray, pos) -> list[float]:
    """``[R | t]`` row-major, as a list of 12 floats."""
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


def _packed(values: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(values, dtype=dtype).tobytes()).decode()


class VisualCollector:
    """The visuals, meshes and missing meshes of one model, within a triangle budget.

    Attributes:
        visuals: The visuals (see the module's text).
        meshes: The meshes the mesh visuals name by index.
        missing: One entry per mesh not drawn: ``"FILE (not found)"``, ``(unreadable: ...)``
            or ``(left out: over the triangle budget)``.
        notes: Lines on what else could not be drawn as the file draws it.
    """

    def __init__(
        self,
        model_path: Path,
        max_triangles: int,
        resolve: Callable[[str], Path | None] | None = None,
    ) -> None:
        """Collect for the model file ``model_path`` (its folder resolves relative meshes)."""
        self.model_path = model_path
        self.budget = max_triangles
        self.resolve = resolve or (lambda name: resolve_mesh(name, model_path))
        self.visuals: list[dict] = []
        self.meshes: list[dict] = []
        self.missing: list[str] = []
        self.notes: list[str] = []
        self._mesh_ids: dict[tuple, int] = {}

    def add(self, body: str, kind: str, size: list[float], pose: list[float], rgba) -> None:
        """A primitive shape on ``body``."""
        self.visuals.append(
            {"body": body, "type": kind, "size": size, "pose": pose, "rgba": rgba or None}
        )

    def add_mesh(self, body: str, filename: str, scale: list[float], pose, rgba) -> None:
        """The mesh file ``filename`` (scaled) on ``body``; read once, listed when not drawn."""
        key = (filename, tuple(scale))
        if key not in self._mesh_ids:
            path = self.resolve(filename)
            if path is None or not path.is_file():
                self.missing.append(f"{filename} (not found)")
                return
            try:
                vertices, faces = _load_mesh(path, scale)
            except Exception as exc:  # noqa: BLE001 - any unreadable mesh: draw a frame instead
                self.missing.append(f"{filename} (unreadable: {type(exc).__name__})")
                return
            if not self.add_mesh_data(key, Path(filename).name, vertices, faces):
                return
        self.add_mesh_visual(body, key, pose, rgba)

    def add_mesh_data(self, key: tuple, file: str, vertices, faces) -> bool:
        """Keep a mesh's vertices and triangles under ``key``; False (listed) over the budget."""
        if len(faces) > self.budget:
            self.missing.append(f"{file} (left out: over the triangle budget)")
            return False
        self.budget -= len(faces)
        self._mesh_ids[key] = len(self.meshes)
        self.meshes.append(
            {"file": file, "positions": _packed(vertices, "<f4"), "indices": _packed(faces, "<u4")}
        )
        return True

    def has_mesh(self, key: tuple) -> bool:
        """Whether a mesh is kept under ``key``."""
        return key in self._mesh_ids

    def add_mesh_visual(self, body: str, key: tuple, pose, rgba) -> None:
        """A visual of the mesh kept under ``key`` on ``body``."""
        self.visuals.append(
            {
                "body": body,
                "type": "mesh",
                "mesh": self._mesh_ids[key],
                "pose": pose,
                "rgba": rgba or None,
            }
        )

    def result(self) -> dict:
        """``{"visuals", "meshes", "missing_meshes", "visual_notes"}``."""
        return {
            "visuals": self.visuals,
            "meshes": self.meshes,
            "missing_meshes": self.missing,
            "visual_notes": self.notes,
        }
