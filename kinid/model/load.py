"""``load_robot``: pick the reader by file extension and build the model."""

from __future__ import annotations

from pathlib import Path

from kinid.errors import ModelFileError
from kinid.model.kinematic_model import KinematicModel
from kinid.model.spec import ModelSpec

__all__ = ["load_robot", "read_spec", "MODEL_SUFFIXES"]

MODEL_SUFFIXES = {".urdf": "urdf", ".xml": "mjcf", ".mjcf": "mjcf"}
"""File extensions :func:`load_robot` understands, and their format."""


def read_spec(path: str | Path) -> ModelSpec:
    """Parse a URDF (``.urdf``) or MJCF (``.xml``, ``.mjcf``) file into a :class:`ModelSpec`.

    Raises:
        ModelFileError: The file is missing, unreadable, malformed, or of an unknown extension.
    """
    path = Path(path)
    kind = MODEL_SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise ModelFileError(
            f"unknown model file extension {path.suffix!r}; expected one of "
            + ", ".join(sorted(MODEL_SUFFIXES)),
            path=path,
        )
    if not path.is_file():
        raise ModelFileError("no such file" if not path.exists() else "not a file", path=path)
    if kind == "urdf":
        from kinid.model.formats.urdf_reader import read_urdf

        return read_urdf(path)
    from kinid.model.formats.mjcf_reader import read_mjcf

    return read_mjcf(path)


def load_robot(path: str | Path) -> KinematicModel:
    """Load a URDF or MJCF file as a learnable :class:`KinematicModel` (float64 parameters).

    Args:
        path: A ``.urdf``, ``.xml`` or ``.mjcf`` file.

    Raises:
        ModelFileError: Bad file (missing, malformed XML with its line, unknown construct).
        ModelStructureError: Bad tree (missing parent/child, loop, two roots).
        UnknownNameError: A joint type no plugin provides (lists the known ones).
    """
    return KinematicModel(read_spec(path))
