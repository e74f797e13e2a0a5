"""What a model's file draws: URDF ``<visual>``, MJCF ``<geom>`` shapes and meshes, xacro too.

:func:`read_visuals` returns, per body, primitive shapes (box, sphere, cylinder, capsule,
ellipsoid) and meshes (STL, OBJ, DAE through trimesh, which yourdfpy brings), each with its pose
in the body's frame (:mod:`kinid.view.visual_parts`). A URDF is read here; an MJCF through
MuJoCo, so ``<default>`` classes apply (:mod:`kinid.view.mjcf_visuals`); a xacro is expanded
first, with the arguments and ``--package`` folders in force (or those given), as
:func:`kinid.load_robot` expands it, and its ``package://`` meshes are found as its packages are.
A URDF's ``package://NAME/...`` is looked for in ``NAME`` folders above the model's file, then
in ``ROS_PACKAGE_PATH``. Meshes that cannot be found or read are listed, never fatal: the viewer
then draws the body as a frame. Meshes larger than ``max_triangles`` in all are left out too
(named as such), so a report stays small.
"""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree

from kinid.view.visual_parts import (
    VisualCollector,
    floats,
    pose_list,
    resolve_mesh,
    rpy_matrix,
)

__all__ = ["read_visuals", "resolve_mesh"]

_XACRO = (".xacro",)


def _urdf(root, out: VisualCollector) -> None:
    colours = {}
    for material in root.iter("material"):
        colour = material.find("color")
        if material.get("name") and colour is not None:
            colours[material.get("name")] = floats(colour.get("rgba"), [0.7, 0.7, 0.7, 1])
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            origin = visual.find("origin")
            xyz = floats(origin.get("xyz") if origin is not None else None, [0, 0, 0])
            rpy = floats(origin.get("rpy") if origin is not None else None, [0, 0, 0])
            pose = pose_list(rpy_matrix(*(rpy + [0, 0, 0])[:3]), xyz)
            material = visual.find("material")
            rgba = None
            if material is not None:
                colour = material.find("color")
                rgba = floats(colour.get("rgba"), [0.7] * 4) if colour is not None else None
                rgba = rgba or colours.get(material.get("name"))
            geometry = visual.find("geometry")
            shape = list(geometry)[0] if geometry is not None and len(geometry) else None
            if shape is None:
                continue
            name = link.get("name")
            if shape.tag == "mesh":
                scale = floats(shape.get("scale"), [1, 1, 1])
                out.add_mesh(name, shape.get("filename", ""), scale, pose, rgba)
            elif shape.tag == "box":
                size = [v / 2 for v in floats(shape.get("size"), [0, 0, 0])]
                out.add(name, "box", size, pose, rgba)
            elif shape.tag == "sphere":
                out.add(name, "sphere", [float(shape.get("radius", 0))], pose, rgba)
            elif shape.tag in ("cylinder", "capsule"):
                size = [float(shape.get("radius", 0)), float(shape.get("length", 0)) / 2]
                out.add(name, shape.tag, size, pose, rgba)


def _xacro(
    path: Path,
    max_triangles: int,
    xacro_args: dict[str, str] | None,
    packages: dict[str, str] | None,
) -> VisualCollector:
    """The visuals of the URDF a xacro file expands to (its meshes found as its packages)."""
    from kinid.errors import KinidError
    from kinid.model.formats.xacro_expand import expand_xacro
    from kinid.model.formats.xacro_packages import PackageFinder
    from kinid.model.formats.xacro_reader import current_xacro_options

    in_force = current_xacro_options()
    args = in_force[0] if xacro_args is None else xacro_args
    finder = PackageFinder(
        start=path.resolve(), given=in_force[1] if packages is None else packages
    )

    def resolve(uri: str) -> Path | None:
        try:
            return finder.resolve_uri(uri)
        except KinidError:
            return None

    out = VisualCollector(path, max_triangles, resolve)
    try:
        expansion = expand_xacro(path, dict(args), finder)
        root = ElementTree.fromstring(expansion.document.toxml())
    except (KinidError, ElementTree.ParseError) as exc:
        out.notes.append(f"{path.name} not drawn: {exc}")
        return out
    _urdf(root, out)
    return out


def read_visuals(
    model_path: str | Path | None,
    max_triangles: int = 200_000,
    *,
    xacro_args: dict[str, str] | None = None,
    packages: dict[str, str] | None = None,
) -> dict:
    """The shapes and meshes ``model_path`` draws (a URDF, MJCF or xacro file).

    Args:
        model_path: The model file (None: nothing drawn).
        max_triangles: Most mesh triangles kept in all.
        xacro_args: A xacro file's arguments (None: those in force, as for
            :func:`kinid.load_robot`).
        packages: ROS package folders (NAME → DIR) of a xacro file (None: those in force).

    Returns:
        ``{"visuals": [...], "meshes": [...], "missing_meshes": [...], "visual_notes": [...]}``;
        empty lists for a file that cannot be read or has no visuals.
    """
    from kinid.view.mjcf_visuals import mjcf_visuals

    if model_path is None or not Path(model_path).is_file():
        return VisualCollector(Path("."), max_triangles).result()
    path = Path(model_path)
    if path.name.lower().endswith(_XACRO):
        return _xacro(path, max_triangles, xacro_args, packages).result()
    out = VisualCollector(path, max_triangles)
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError):
        return out.result()
    if root.tag == "robot":
        _urdf(root, out)
    elif root.tag == "mujoco":
        mjcf_visuals(path, out)
    return out.result()
