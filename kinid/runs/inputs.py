"""What started a run: the model and data it read, with their digests (``run.json``).

``kinid identify`` records its inputs (paths as given and absolute, the reading options, the
SHA-256 of each input, :func:`input_digest`) in the checkpoint's ``run.json``; :func:`read_inputs`
reads the same inputs again to resume, refusing those that changed since.

An input is a file or a directory: a ROS 2 bag is its directory (``metadata.yaml`` and the
storage files it lists), and its ``.db3`` / ``.mcap`` file stands for the whole bag, since the
reader reads the directory. A directory's digest covers the files it consists of, by name and
content (:func:`directory_digest`). A xacro model's digest covers the xacro and every file it
included (:func:`model_digest`), and it is read again with the arguments and package folders
the run was started with (``xacro_args``, ``packages``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path, PurePath

from kinid.model.kinematic_model import KinematicModel
from kinid.model.load import load_robot
from kinid.recording.io import read_recording
from kinid.recording.recording import Recording
from kinid.runs.layout import CheckpointError

__all__ = [
    "BAG_METADATA",
    "bag_files",
    "directory_digest",
    "file_digest",
    "input_digest",
    "model_digest",
    "read_inputs",
]

BAG_METADATA = "metadata.yaml"
"""The file that makes a directory a ROS 2 bag."""


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def bag_files(directory: str | Path) -> list[str]:
    """The files a ROS 2 bag directory consists of: ``metadata.yaml`` and its storage files.

    The storage files are those ``metadata.yaml`` lists (``relative_file_paths``, taken by name
    in the directory, as rosbags does); when it cannot be read as YAML, every other file of the
    directory. Sorted names, relative to ``directory``.
    """
    directory = Path(directory)
    try:
        from ruamel.yaml import YAML  # rosbags' YAML reader: there wherever a bag can be read

        text = (directory / BAG_METADATA).read_text(encoding="utf-8")
        listed = YAML(typ="safe").load(text)["rosbag2_bagfile_information"]
        storage = {PurePath(str(name)).name for name in listed["relative_file_paths"]}
    except Exception:  # noqa: BLE001 - no ruamel, or a damaged metadata.yaml: the reader says why
        storage = {p.name for p in directory.iterdir() if p.is_file()}
    return sorted({BAG_METADATA, *storage})


def directory_digest(directory: str | Path) -> str:
    """SHA-256 over the files of a directory, by name and content, as hex.

    A ROS 2 bag's files are :func:`bag_files` (a file added beside them changes nothing); any
    other directory's are every file below it. The digest is that of the lines
    ``NAME NUL SHA-256-OF-ITS-BYTES`` (sorted by name; a listed file that is missing:
    ``NAME NUL missing``).
    """
    directory = Path(directory)
    if (directory / BAG_METADATA).is_file():
        names = bag_files(directory)
    else:
        names = sorted(p.relative_to(directory).as_posix() for p in directory.rglob("*"))
        names = [name for name in names if (directory / name).is_file()]
    digest = hashlib.sha256()
    for name in names:
        path = directory / name
        content = file_digest(path) if path.is_file() else "missing"
        digest.update(f"{name}\0{content}\n".encode())
    return digest.hexdigest()


def _bag_directory(path: Path) -> Path | None:
    """The ROS 2 bag directory ``path`` is, or is a storage file of; None for anything else."""
    from kinid.recording.formats.rosbag import bag_location

    location = bag_location(path)
    return location if location is not None and location.is_dir() else None


def input_digest(path: str | Path) -> str:
    """SHA-256 of an input, as hex: a file's bytes; a directory's files (:func:`directory_digest`).

    A ROS 2 bag's ``.db3`` / ``.mcap`` file is digested as its bag directory (what is read).
    """
    path = Path(path)
    if path.is_dir():
        return directory_digest(path)
    bag = _bag_directory(path)
    return directory_digest(bag) if bag is not None else file_digest(path)


def model_digest(model: KinematicModel, path: str | Path) -> str:
    """The digest of the model file ``model`` was read from (at ``path``), as hex.

    A xacro's is that of the xacro and every file it included
    (:func:`kinid.model.formats.xacro_reader.xacro_digest`); any other file's its
    :func:`input_digest`.
    """
    from kinid.model.formats.xacro_reader import xacro_record

    record = xacro_record(model)
    return record["digest"] if record is not None else input_digest(path)


def read_inputs(inputs: dict, *, check: bool = True) -> tuple[KinematicModel, Recording]:
    """Load the model and read the recording that ``inputs`` (``run.json``'s) name.

    Args:
        inputs: ``robot``, ``data`` (paths as given and ``*_abs``), ``format``,
            ``allow_pickle``, ``units``, ``mapping``, a xacro's ``xacro_args`` and ``packages``
            and, with ``check``, ``digests``.
        check: Refuse inputs whose :func:`input_digest` differs from ``inputs["digests"]``.

    Raises:
        CheckpointError: An input changed since the run started.
        KinidError: The input cannot be read (as for a new run).
    """
    paths = {}
    for key in ("robot", "data"):
        given = Path(inputs[key])
        absolute = Path(inputs.get(f"{key}_abs", given))
        paths[key] = given if given.resolve() == absolute else absolute
    model = load_robot(
        paths["robot"],
        xacro_args=inputs.get("xacro_args") or {},
        packages=inputs.get("packages") or {},
    )
    recording = read_recording(
        paths["data"],
        format=inputs.get("format"),
        allow_pickle=bool(inputs.get("allow_pickle", False)),
        units=inputs.get("units"),
        mapping=inputs.get("mapping") or None,
    )
    if check:
        for key, path in paths.items():
            expected = inputs.get("digests", {}).get(key)
            found = model_digest(model, path) if key == "robot" else input_digest(path)
            if expected is not None and found != expected:
                what, why = _changed(path, "model" if key == "robot" else "data")
                if key == "robot" and found != input_digest(path):  # a xacro's digest
                    why = "the SHA-256 of the xacro or a file it includes differs"
                raise CheckpointError(
                    f"the {what} changed since the run started ({why}); a resumed run would not "
                    "match. Start a new run",
                    path=inputs.get("directory", path),
                )
    return model, recording


def _changed(path: Path, kind: str) -> tuple[str, str]:
    """What changed (``KIND file PATH``, a bag's file or directory) and how it is known."""
    bag = path if path.is_dir() else _bag_directory(path)
    if bag is None:
        return f"{kind} file {path}", "its SHA-256 differs"
    where = "directory" if bag == path else f"file {path} of the ROS 2 bag"
    listed = (bag / BAG_METADATA).is_file()
    what = "metadata.yaml or a storage file it lists" if listed else "a file in it"
    return f"{kind} {where} {bag}", f"the SHA-256 of {what} differs"
