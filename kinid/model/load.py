"""Reading and writing model files through the registered model formats.

A model format is a :class:`kinid.model.formats.base.ModelFormat` subclass that a plugin
registers through the ``register_model_formats`` hook; the built-in ``urdf`` (``.urdf``),
``mjcf`` (``.xml``, ``.mjcf``) and ``xacro`` (``.urdf.xacro``, ``.xacro``; read only) come from
the plugin ``kinid_plugins.model_formats`` exactly as a
third party's would. :func:`read_spec` and :func:`load_robot` pick the format by name or by the
file's suffix (the longest suffix that ends the name; ties go to the format registered first), and
:func:`write_model` likewise among the formats that can write.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from kinid.errors import ModelFileError, UnknownNameError
from kinid.model.formats.base import ModelFormat
from kinid.model.spec import ModelSpec
from kinid.plugins.manager import model_formats

if TYPE_CHECKING:
    from kinid.model.kinematic_model import KinematicModel

__all__ = [
    "available_model_formats",
    "model_suffixes",
    "model_format_for",
    "read_spec",
    "load_robot",
    "write_model",
]


def available_model_formats(*, writable: bool = False) -> list[type[ModelFormat]]:
    """The registered model formats (only those that can write, if asked).

    In registration order (built-in plugins load first): ties between formats that match a file
    equally well go to the first.
    """
    formats = model_formats().in_registration_order()
    return [fmt for fmt in formats if fmt.can_write() or not writable]


def model_suffixes(*, writable: bool = False) -> dict[str, str]:
    """File-name suffix → the name of the (first, writable if asked) format it selects."""
    suffixes: dict[str, str] = {}
    for fmt in available_model_formats(writable=writable):
        for suffix in fmt.suffixes:
            suffixes.setdefault(suffix, fmt.name)
    return suffixes


def model_format_for(
    path: str | Path, format: str | None = None, *, writable: bool = False
) -> type[ModelFormat]:
    """The format named ``format``, or else the one whose suffix ends ``path``'s name.

    Args:
        path: The model file.
        format: A registered format's name (``urdf``, ``mjcf``), or None to choose by suffix.
        writable: Choose among the formats that can write.

    Raises:
        UnknownNameError: ``format`` names no (writable) format; lists the available ones.
        ModelFileError: No (writable) format's suffix ends the file name; lists the suffixes.
    """
    path = Path(path)
    formats = available_model_formats(writable=writable)
    kind = "writable model format" if writable else "model format"
    if format is not None:
        from_name = {fmt.name: fmt for fmt in formats}
        if format.lower() not in from_name:
            raise UnknownNameError(kind, format, from_name)
        return from_name[format.lower()]
    name = path.name.lower()
    best: tuple[int, type[ModelFormat]] | None = None
    for fmt in formats:
        length = max((len(s) for s in fmt.suffixes if name.endswith(s)), default=0)
        if length and (best is None or length > best[0]):
            best = (length, fmt)
    if best is None:
        known = sorted(model_suffixes(writable=writable))
        expected = (
            f"expected one of {', '.join(known)}"
            if known
            else f"no {kind} is registered (see KINID_DISABLE_PLUGINS, KINID_LOAD_PLUGINS and "
            "`kinid plugins --all`)"
        )
        raise ModelFileError(
            f"unknown model file extension {path.suffix!r}"
            + (" for writing" if writable else "")
            + f"; {expected}",
            path=path,
        )
    return best[1]


def read_spec(
    path: str | Path,
    format: str | None = None,
    *,
    xacro_args: dict[str, str] | None = None,
    packages: dict[str, str] | None = None,
) -> ModelSpec:
    """Parse a model file (URDF ``.urdf``, MJCF ``.xml`` / ``.mjcf``, xacro, ...) into a spec.

    Args:
        path: The file.
        format: A registered model format's name; by default chosen by the file's suffix.
        xacro_args: A xacro file's arguments (``NAME:=VALUE`` of ``xacro``'s command line);
            None: those in force (:func:`kinid.model.formats.xacro_reader.xacro_options`).
        packages: ROS package folders (NAME → DIR) looked in first for ``$(find)`` and
            ``package://``; None: those in force.

    Raises:
        ModelFileError: The file is missing, unreadable, malformed, or of an unknown extension.
        UnknownNameError: ``format`` names no registered format.
    """
    path = Path(path)
    fmt = model_format_for(path, format)
    if not path.is_file():
        raise ModelFileError("no such file" if not path.exists() else "not a file", path=path)
    if xacro_args is None and packages is None:
        return fmt().read(path)
    from kinid.model.formats.xacro_reader import current_xacro_options, xacro_options

    in_force = current_xacro_options()
    args = in_force[0] if xacro_args is None else xacro_args
    with xacro_options(args, in_force[1] if packages is None else packages):
        return fmt().read(path)


def load_robot(
    path: str | Path,
    format: str | None = None,
    *,
    xacro_args: dict[str, str] | None = None,
    packages: dict[str, str] | None = None,
) -> KinematicModel:
    """Load a model file as a learnable :class:`KinematicModel` (float64 parameters).

    Args:
        path: A ``.urdf``, ``.xml``, ``.mjcf``, ``.urdf.xacro`` or ``.xacro`` file (or one of a
            plugin's model formats).
        format: A registered model format's name; by default chosen by the file's suffix.
        xacro_args: A xacro file's arguments (NAME → VALUE), as for :func:`read_spec`.
        packages: ROS package folders (NAME → DIR), as for :func:`read_spec`.

    Raises:
        ModelFileError: Bad file (missing, malformed XML with its line, unknown construct).
        ModelStructureError: Bad tree (missing parent/child, loop, two roots).
        UnknownNameError: A joint type no plugin provides (lists the known ones).
    """
    from kinid.model.kinematic_model import KinematicModel  # torch: read_spec needs none

    return KinematicModel(read_spec(path, format, xacro_args=xacro_args, packages=packages))


def write_model(model: KinematicModel, path: str | Path, format: str | None = None) -> None:
    """Write ``model``'s current geometry to ``path`` atomically, in the format of its suffix.

    Args:
        model: The model.
        path: The output file (``.urdf``, ``.xml``, ``.mjcf``, or a plugin format's suffix).
        format: A registered model format's name; by default chosen by the suffix.

    Raises:
        ModelFileError: No format that can write has the file's suffix (lists the suffixes).
        UnknownNameError: ``format`` names no format that can write.
        ExportError: The model cannot be expressed in the format.
    """
    model_format_for(path, format, writable=True)().write(model, Path(path))
