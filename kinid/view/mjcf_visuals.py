"""What an MJCF file draws, as MuJoCo draws it: its geoms after ``<default>`` classes.

:func:`mjcf_visuals` lets MuJoCo parse and compile the file (``mujoco.MjSpec``), so every geom
has the type, size, pose, colour and mesh its ``class`` / ``childclass`` defaults give it,
``fromto`` is resolved and meshes are scaled and placed as MuJoCo places them; kinid does not
re-implement the defaults. Meshes that are not found or that MuJoCo cannot read are taken out
(with the geoms that use them) and listed; the geoms of groups 3 and up (hidden in MuJoCo's
viewer: collision geoms, by convention), planes and height fields are not drawn. A file MuJoCo
cannot compile for another reason is read geom by geom without its defaults
(:func:`raw_mjcf`), and a note says so.
"""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from kinid.view.visual_parts import VisualCollector, floats, pose_list, quat_matrix

__all__ = ["mjcf_visuals", "raw_mjcf", "VISIBLE_GROUPS"]

VISIBLE_GROUPS = 3
"""Geom groups below this are drawn (MuJoCo's viewer shows groups 0, 1 and 2 by default)."""

_TYPES = {2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}
"""``mjtGeom`` values kinid draws → visual types (plane 0, hfield 1 and SDF 8 are not drawn)."""
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
"""A geom's rgba when it has none; a geom with a material and this rgba takes the material's."""


def _mesh_file(spec, mesh, model_path: Path) -> Path:
    """Where MuJoCo looks for ``mesh``'s file: the model's folder / meshdir / file."""
    file = Path(mesh.file)
    if file.is_absolute():
        return file
    return model_path.parent / (spec.meshdir or "") / file


def _drop_mesh(spec, mesh) -> None:
    for geom in list(spec.geoms):
        if geom.meshname == mesh.name:
            spec.delete(geom)
    spec.delete(mesh)


def _compile(spec, model_path: Path, out: VisualCollector):
    """The compiled model, with the meshes MuJoCo cannot find or read taken out and listed."""
    spec.compiler.discardvisual = False  # the visual geoms are the point here
    spec.compiler.fusestatic = False  # keep MuJoCo's body ids (kinid's body_<id> names)
    for mesh in list(spec.meshes):
        if mesh.file and not _mesh_file(spec, mesh, model_path).is_file():
            out.missing.append(f"{mesh.file} (not found)")
            _drop_mesh(spec, mesh)
    for _ in range(len(spec.meshes) + 1):
        try:
            return spec.compile()
        except ValueError as exc:
            culprit = next(
                (m for m in spec.meshes if m.file and Path(m.file).name in str(exc)), None
            )
            if culprit is None:
                raise
            reason = str(exc).strip().splitlines()[0].removeprefix("Error: ")
            out.missing.append(f"{culprit.file} (unreadable: {reason})")
            _drop_mesh(spec, culprit)
    raise ValueError("MuJoCo kept failing on the model's meshes")


def _rgba(model, g: int) -> list[float]:
    rgba = [float(v) for v in model.geom_rgba[g]]
    material = int(model.geom_matid[g])
    if material >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = [float(v) for v in model.mat_rgba[material]]
    return rgba


def _body_name(model, body: int) -> str:
    if body == 0:
        return "world"
    return model.body(body).name or f"body_{body}"


def _from_model(model, spec_files: dict[str, str], out: VisualCollector) -> None:
    for g in range(model.ngeom):
        kind = _TYPES.get(int(model.geom_type[g]))
        rgba = _rgba(model, g)
        if kind is None or int(model.geom_group[g]) >= VISIBLE_GROUPS or rgba[3] <= 0:
            continue
        body = _body_name(model, int(model.geom_bodyid[g]))
        pose = pose_list(quat_matrix(*model.geom_quat[g]), model.geom_pos[g])
        if kind != "mesh":
            size = [float(v) for v in model.geom_size[g]]
            out.add(body, kind, size[: {"sphere": 1, "capsule": 2, "cylinder": 2}.get(kind, 3)],
                    pose, rgba)  # fmt: skip
            continue
        mesh = int(model.geom_dataid[g])
        key = ("mjcf", mesh)
        if not out.has_mesh(key):
            start, count = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            first, faces = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            name = model.mesh(mesh).name
            file = Path(spec_files.get(name) or name).name
            vertices = model.mesh_vert[start : start + count]
            if not out.add_mesh_data(key, file, vertices, model.mesh_face[first : first + faces]):
                continue
        out.add_mesh_visual(body, key, pose, rgba)


def mjcf_visuals(model_path: Path, out: VisualCollector) -> None:
    """Collect what the MJCF file ``model_path`` draws into ``out``, through MuJoCo."""
    try:
        import mujoco  # imported only for an MJCF model's visuals

        spec = mujoco.MjSpec.from_file(str(model_path))
        files = {m.name: m.file for m in spec.meshes}
        model = _compile(spec, model_path, out)
    except Exception as exc:  # noqa: BLE001 - whatever MuJoCo refuses: the raw reader
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        out.notes.append(
            f"MuJoCo could not compile {model_path.name} ({reason}): its geoms are drawn "
            "without their <default> classes"
        )
        out.missing.clear()
        try:
            raw_mjcf(ElementTree.parse(model_path).getroot(), out)
        except (ElementTree.ParseError, OSError):
            pass
        return
    _from_model(model, files, out)


def raw_mjcf(root, out: VisualCollector) -> None:
    """Collect the ``<geom>`` elements of an MJCF tree as written (no defaults, no includes)."""
    compiler = root.find("compiler")
    meshdir = compiler.get("meshdir", "") if compiler is not None else ""
    meshes = {}
    for mesh in root.iter("mesh"):
        if mesh.get("file"):
            name = mesh.get("name") or Path(mesh.get("file")).stem
            scale = floats(mesh.get("scale"), [1, 1, 1])
            meshes[name] = (str(Path(meshdir) / mesh.get("file")), scale)
    for body in root.iter("body"):
        for geom in body.findall("geom"):
            _raw_geom(body.get("name"), geom, meshes, out)
    world = root.find("worldbody")
    if world is not None:
        for geom in world.findall("geom"):
            if geom.get("type") != "plane":
                _raw_geom("world", geom, meshes, out)


def _raw_geom(body: str, geom, meshes: dict, out: VisualCollector) -> None:
    kind = geom.get("type", "mesh" if geom.get("mesh") else "sphere")
    pos = floats(geom.get("pos"), [0, 0, 0])
    rot = quat_matrix(*floats(geom.get("quat"), [1, 0, 0, 0])[:4])
    size = floats(geom.get("size"), [0.005, 0.005, 0.005])
    rgba = floats(geom.get("rgba"), []) or None
    if geom.get("fromto") and kind in ("capsule", "cylinder", "box", "ellipsoid"):
        ends = np.asarray(floats(geom.get("fromto"), [0] * 6)[:6]).reshape(2, 3)
        axis = ends[1] - ends[0]
        length = float(np.linalg.norm(axis))
        z = axis / length if length else np.array([0.0, 0.0, 1.0])
        helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        rot = np.stack([x, np.cross(z, x), z], 1)
        pos = ends.mean(0).tolist()
        size = [size[0], length / 2]
    pose = pose_list(rot, pos)
    if kind == "mesh" and geom.get("mesh") in meshes:
        filename, scale = meshes[geom.get("mesh")]
        out.add_mesh(body, filename, scale, pose, rgba)
    elif kind in _TYPES.values():
        out.add(body, kind, size, pose, rgba)
