"""The built-in model file formats: ``urdf``, ``mjcf`` (MuJoCo XML) and ``xacro`` (read only).

Each is a :class:`kinid.ModelFormat` subclass registered through the ``register_model_formats``
hook, exactly as a third-party plugin would; the readers and writers they wrap are the public
functions of :mod:`kinid.model.formats` (documented there). :func:`kinid.load_robot` picks one
by the file's suffix, :meth:`kinid.KinematicModel.to_urdf` / ``to_mjcf`` and ``kinid convert``
by name or by the output's suffix.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import kinid
from kinid.model.formats.base import ModelFormat
from kinid.model.formats.xacro_reader import XACRO_SUFFIXES

if TYPE_CHECKING:
    from kinid.model.kinematic_model import KinematicModel
    from kinid.model.spec import ModelSpec

# the readers and writers are imported by the methods that use them: loading the plugins
# imports no XML library, and reading a model no torch (the writers' checks need it)

__all__ = ["UrdfFormat", "MjcfFormat", "XacroFormat"]


class UrdfFormat(ModelFormat):
    """URDF (:mod:`kinid.model.formats.urdf_reader`, :mod:`kinid.model.formats.urdf_writer`)."""

    name = "urdf"
    suffixes = (".urdf",)
    description = "URDF robot description (links and joints), full float64 precision on export"

    def read(self, path: Path) -> ModelSpec:
        """Read with :func:`kinid.model.formats.urdf_reader.read_urdf`."""
        from kinid.model.formats.urdf_reader import read_urdf

        return read_urdf(path)

    def write(self, model: KinematicModel, path: Path) -> None:
        """Write with :func:`kinid.model.formats.urdf_writer.write_urdf`."""
        from kinid.model.formats.urdf_writer import write_urdf

        write_urdf(model, path)


class MjcfFormat(ModelFormat):
    """MuJoCo XML, read and written (:mod:`kinid.model.formats.mjcf_reader`, ``mjcf_writer``)."""

    name = "mjcf"
    suffixes = (".xml", ".mjcf")
    description = "MuJoCo MJCF model (bodies, joints, sites), read as MuJoCo's compiler would"

    def read(self, path: Path) -> ModelSpec:
        """Read with :func:`kinid.model.formats.mjcf_reader.read_mjcf`."""
        from kinid.model.formats.mjcf_reader import read_mjcf

        return read_mjcf(path)

    def write(self, model: KinematicModel, path: Path) -> None:
        """Write with :func:`kinid.model.formats.mjcf_writer.write_mjcf`."""
        from kinid.model.formats.mjcf_writer import write_mjcf

        write_mjcf(model, path)


class XacroFormat(ModelFormat):
    """xacro, expanded by ROS's ``xacro`` and read as URDF (``kinid.model.formats.xacro_reader``).

    Read only: a model read from a xacro is written as the URDF it expands to, with its changes.
    """

    name = "xacro"
    suffixes = XACRO_SUFFIXES
    description = "xacro robot description, expanded (--xacro-arg, --package) and read as URDF"

    def read(self, path: Path) -> ModelSpec:
        """Read with :func:`kinid.model.formats.xacro_reader.read_xacro`."""
        from kinid.model.formats.xacro_reader import read_xacro

        return read_xacro(path)


@kinid.hookimpl
def register_model_formats(register):
    """Register urdf, mjcf and xacro."""
    register(UrdfFormat)
    register(MjcfFormat)
    register(XacroFormat)
