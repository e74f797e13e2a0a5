"""Reading and writing recording files through the registered recording formats.

A recording format is a :class:`kinid.recording.format.RecordingFormat` subclass that a plugin
registers through the ``register_recording_formats`` hook; the built-in ones come from the plugin
``kinid_plugins.recording_formats`` exactly as a third party's would:

``npz`` (``.npz``, read and write)
    NumPy archive of ``(frames, 4, 4)`` arrays per body (:mod:`kinid.recording.formats.npz`).
``npy`` (``.npy``, read only, needs ``allow_pickle``)
    Pickled dict of such arrays (:mod:`kinid.recording.formats.npy`).
``csv`` (``.csv``, read and write)
    The kinid wide CSV (:mod:`kinid.recording.formats.kinid_csv`).
``motive`` and ``testbench`` (``.csv``, read only)
    OptiTrack Motive exports and knee-testbench CSVs (:mod:`kinid.recording.formats.motive`,
    :mod:`kinid.recording.formats.testbench_csv`).
``c3d`` (``.c3d``, read only, needs ``ezc3d``)
    Marker clusters fitted as rigid bodies (:mod:`kinid.recording.formats.c3d`).

:func:`read_recording` takes the format named by ``format``, or else the one whose suffix the
file name ends with (the longest suffix wins). Where several formats share that suffix
(``.csv``), each one's :meth:`~kinid.recording.format.RecordingFormat.sniff` looks at the file:
one that says yes wins over one that cannot tell, which wins over one that says no; ties go to
the format registered first (built-in plugins load before third-party ones). Every problem with
a file (missing, a directory, unreadable, corrupt, unusable content, no format for it) raises
:class:`kinid.DataError` naming it; an unknown format lists the available ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from kinid.atomic import WriteError
from kinid.errors import DataError
from kinid.plugins.manager import recording_formats
from kinid.recording.format import RecordingFormat
from kinid.recording.limits import check_input_file
from kinid.recording.recording import Recording
from kinid.recording.units import check_unit

__all__ = [
    "available_recording_formats",
    "resolve_recording_format",
    "read_recording",
    "write_recording",
]

_SNIFF_RANK = {True: 0, None: 1, False: 2}


def available_recording_formats(*, writable: bool = False) -> list[type[RecordingFormat]]:
    """The registered recording formats (those that can write, if asked).

    In registration order (built-in plugins load first): ties between formats that match a file
    equally well go to the first.
    """
    formats = recording_formats().in_registration_order()
    return [fmt for fmt in formats if fmt.can_write() or not writable]


def _listing(formats: Sequence[type[RecordingFormat]]) -> str:
    if not formats:
        return (
            "none (no plugin registers one; see KINID_DISABLE_PLUGINS, KINID_LOAD_PLUGINS and "
            "`kinid plugins --all`)"
        )
    return ", ".join(f"{f.name} ({', '.join(f.suffixes)})" for f in formats)


def resolve_recording_format(
    path: Path, format: str | None = None, *, writable: bool = False
) -> type[RecordingFormat]:
    """The format named by ``format``, or else the one ``path`` is in (see the module docstring).

    Args:
        path: The file (read by the ``sniff`` of formats sharing its suffix, if it exists).
        format: A format name (case-insensitive), or None to choose by the file.
        writable: Choose among the formats that can write.

    Raises:
        DataError: ``format`` names no (writable) format, or no (writable) format's suffix ends
            the file name; the message lists the available formats and their suffixes.
    """
    what = "writable recording" if writable else "recording"
    formats = available_recording_formats(writable=writable)
    if format is not None:
        for fmt in formats:
            if fmt.name == format.lower():
                return fmt
        raise DataError(
            f"unknown {what} format {format!r}; valid formats: {_listing(formats)}", path=path
        )
    name = path.name.lower()
    longest = {f: max((len(s) for s in f.suffixes if name.endswith(s)), default=0) for f in formats}
    best = max(longest.values(), default=0)
    matches = [f for f in formats if best and longest[f] == best]
    if not matches:
        raise DataError(
            f"unknown {what} format for a {path.suffix or 'suffix-less'} file: cannot tell the "
            f"{what} format from the file name; available formats (and their extensions): "
            f"{_listing(formats)}" + ("; or pass the format explicitly" if formats else ""),
            path=path,
        )
    if len(matches) == 1:
        return matches[0]
    verdicts = [_SNIFF_RANK[fmt().sniff(path)] for fmt in matches]
    return matches[verdicts.index(min(verdicts))]


def read_recording(
    path: str | Path,
    *,
    format: str | None = None,
    allow_pickle: bool = False,
    units: str | None = None,
    mapping: Mapping[str, str] | None = None,
) -> Recording:
    """Read a recording file.

    Args:
        path: The file.
        format: A registered format's name (``kinid plugins --all`` lists them); by default
            chosen by the file's extension and, for a shared one, its content.
        allow_pickle: Allow formats that unpickle (``npy``); unpickling can run arbitrary code.
        units: ``m``, ``cm`` or ``mm``: the length unit of the file's positions, overriding what
            the file says.
        mapping: Data body name → model body name, applied after reading (only the named bodies
            are renamed).

    Returns:
        The recording in metres, with ``meta["format"]`` set to the format's name.

    Raises:
        DataError: The file is missing, a directory, unreadable, corrupt or of an unknown format,
            its content is unusable, ``units`` is unknown, or ``mapping`` names a body the data
            lacks.
    """
    path = Path(path)
    if units is not None:
        check_unit(units, path)
    try:
        if not path.exists():
            raise DataError("no such file", path=path)
        if path.is_dir() and (path / "metadata.yaml").is_file():
            format = format or "rosbag"  # a ROS 2 bag is a directory, whatever its name
        elif path.is_dir():
            raise DataError(
                "is a directory, expected a recording file or a ROS 2 bag directory (one with "
                "a metadata.yaml)",
                path=path,
            )
        fmt = resolve_recording_format(path, format)
        if path.is_dir() and fmt.name != "rosbag":
            raise DataError(
                f"is a ROS 2 bag directory; format {fmt.name!r} reads files: read it as "
                "format 'rosbag' (or without a format)",
                path=path,
            )
        if fmt.name != "rosbag":  # a bag is streamed: its size does not matter
            check_input_file(path)
        recording = fmt().read(path, allow_pickle=allow_pickle, units=units)
    except OSError as exc:
        raise DataError(f"cannot read the file: {exc.strerror or exc}", path=path) from exc
    recording.meta["format"] = fmt.name
    if mapping:
        recording = recording.rename(mapping)
    return recording


def write_recording(recording: Recording, path: str | Path, *, format: str | None = None) -> None:
    """Write a recording atomically (readers see the old file or the whole new one).

    Args:
        recording: What to write; poses are written in metres.
        path: The output file; missing parent directories are created.
        format: ``npz`` or ``csv`` (any registered format that can write); by default chosen by
            the extension.

    Raises:
        DataError: An unknown or read-only format, a body name the format cannot hold, or the
            file cannot be written.
    """
    path = Path(path)
    fmt = resolve_recording_format(path, format, writable=True)
    try:
        fmt().write(recording, path)
    except WriteError as exc:  # from the atomic write: a full disk says how much space is left
        raise DataError(f"cannot write the file: {exc.reason}", path=path) from exc
    except OSError as exc:
        raise DataError(f"cannot write the file: {exc.strerror or exc}", path=path) from exc
