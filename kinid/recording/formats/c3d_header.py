"""Checks of a C3D file's header and parameter section before ezc3d reads it.

ezc3d trusts the file's header and parameter section, and several kinds of damage there crash it
(a segmentation fault, not an exception). So before ezc3d sees a file, :func:`check_c3d_layout`
checks its header and every parameter record (records inside the section, known data types, at
most 7 dimensions, unique groups, the counts ezc3d reads being numbers, the data section after
the parameters, the frames the header claims fitting the file's size); a file that fails is
refused as damaged, naming the record and its byte offset.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

from kinid.errors import DataError

__all__ = ["check_c3d_layout"]

_PARAMETER_TYPES = (-1, 1, 2, 4)  # char, byte, 16-bit integer, float
_MAX_DIMENSIONS = 7  # the C3D specification's limit
_PROCESSORS = (84, 85, 86)  # Intel, DEC, MIPS
_NUMERIC_PARAMETERS = frozenset(
    {
        "POINT:USED",
        "POINT:SCALE",
        "POINT:RATE",
        "POINT:DATA_START",
        "POINT:FRAMES",
        "ANALOG:USED",
        "ANALOG:GEN_SCALE",
        "ANALOG:RATE",
        "FORCE_PLATFORM:USED",
        "ROTATION:USED",
        "ROTATION:DATA_START",
        "ROTATION:RATE",
        "ROTATION:RATIO",
    }
)
"""Parameters ezc3d reads as a number: text or an empty array in one crashes it."""


def _check_parameters(section: bytes, base: int, big_endian: bool, path: Path) -> int:
    """Walk the parameter records of a C3D file and refuse a damaged layout; where they end.

    ezc3d trusts these records (a dimension count above 127, text without dimensions, a
    description running into the next record, two groups of one number or an empty
    ``ROTATION:RATIO`` crash it), so every record must lie inside the parameter section, with a
    known data type, at most :data:`_MAX_DIMENSIONS` dimensions (text at least one) and its
    data and description ending before the next record; group numbers and names must be
    unique, every parameter's group must exist, a parameter name must be unique in its group
    (ezc3d refuses these last three itself), and the parameters ezc3d reads as numbers
    (:data:`_NUMERIC_PARAMETERS`) must hold at least one number.

    Returns:
        The offset in ``section`` just past the last record.
    """
    word = ">h" if big_endian else "<h"
    groups: dict[int, str] = {}
    parameters: dict[tuple[int, str], tuple[int, int, str]] = {}  # → (type, values, where)
    position, index, end = 4, 0, 4
    while True:
        if position + 2 > len(section):
            break
        length = abs(struct.unpack_from("b", section, position)[0])
        if length == 0:
            break  # the end marker
        index += 1
        group = struct.unpack_from("b", section, position + 1)[0]
        offset_at = position + 2 + length
        if offset_at + 3 > len(section):
            raise _overrun(section, path)
        name = section[position + 2 : offset_at].decode("ascii", errors="replace").upper()
        where = f"parameter record {index} ({name!r}, byte {base + position})"
        step = struct.unpack_from(word, section, offset_at)[0]
        end = offset_at + 2
        if group == 0:
            raise DataError(f"{where}: group number 0; a damaged file", path=path)
        if group > 0:  # a parameter of group `group`
            if end + 2 > len(section):
                raise _overrun(section, path)
            kind, dims = struct.unpack_from("b", section, end)[0], section[end + 1]
            if kind not in _PARAMETER_TYPES:
                raise DataError(
                    f"{where}: unknown data type {kind} (valid: -1, 1, 2, 4); a damaged file",
                    path=path,
                )
            if dims > _MAX_DIMENSIONS or (kind == -1 and dims == 0):
                raise DataError(
                    f"{where}: {dims} dimensions (at most {_MAX_DIMENSIONS}, at least 1 for "
                    "text); a damaged file",
                    path=path,
                )
            end += 2 + dims
            if end > len(section):
                raise _overrun(section, path)
            values = math.prod(section[end - dims : end])
            end += abs(kind) * values
            if (group, name) in parameters:
                raise DataError(f"{where}: a second parameter {name!r} in its group", path=path)
            parameters[(group, name)] = (kind, values, where)
        else:
            if -group in groups or name in groups.values():
                raise DataError(
                    f"{where}: a second group numbered {-group} or named {name!r}; a damaged file",
                    path=path,
                )
            groups[-group] = name
        if end >= len(section):
            raise _overrun(section, path)
        end += 1 + section[end]  # the description
        if end > len(section):
            raise _overrun(section, path)
        if step == 0:
            break  # the last record
        if offset_at + step < end:
            raise DataError(
                f"{where}: the next record starts at byte {base + offset_at + step}, inside this "
                f"one (which ends at byte {base + end}); a damaged file",
                path=path,
            )
        position = offset_at + step
    for (group, name), (kind, values, where) in parameters.items():
        if group not in groups:
            raise DataError(f"{where}: its group {group} is not defined; a damaged file", path=path)
        qualified = f"{groups[group]}:{name}"
        if qualified in _NUMERIC_PARAMETERS and (kind == -1 or values == 0):
            raise DataError(
                f"{where}: {qualified} must hold a number; got "
                + ("text" if kind == -1 else "no value")
                + "; a damaged file",
                path=path,
            )
    return end


def _overrun(section: bytes, path: Path) -> DataError:
    return DataError(
        f"the parameter records run past the end of the parameter section ({len(section)} "
        "bytes); a damaged or truncated file",
        path=path,
    )


def check_c3d_layout(path: Path) -> tuple[int, int]:
    """Check the header and parameter section before ezc3d reads them; the header frame range.

    Raises:
        DataError: Not C3D (no signature, no parameter section), a damaged parameter section,
            a data section that starts inside the parameters, or a frame count the file's size
            cannot hold.
    """
    size = path.stat().st_size
    with path.open("rb") as handle:
        head = handle.read(512)
        section = b""
        if len(head) == 512 and head[0] >= 2:
            handle.seek((head[0] - 1) * 512)
            section = handle.read(4)
            if len(section) == 4 and section[2] > 0:
                handle.seek((head[0] - 1) * 512)
                section = handle.read(section[2] * 512)
    if len(head) < 512 or head[1] != 0x50 or len(section) < 4:
        raise DataError(
            "is not a C3D file (its 512-byte header lacks the C3D signature 0x50 in byte 2, or "
            "its parameter section is missing)",
            path=path,
        )
    processor = section[3]
    if processor not in _PROCESSORS:
        raise DataError(
            f"unknown processor type {processor} in the parameter section (valid: 84 Intel, "
            "85 DEC, 86 MIPS); a damaged file",
            path=path,
        )
    big_endian = processor == 86
    if section[2] == 0:
        raise DataError("the parameter section is empty (0 blocks); a damaged file", path=path)
    records_end = _check_parameters(section, (head[0] - 1) * 512, big_endian, path)
    # The frame range as the file's header says (ezc3d adapts its own copy to what it read).
    points, analogs, first, last = struct.unpack_from(">HHHH" if big_endian else "<HHHH", head, 2)
    data_block = struct.unpack_from(">H" if big_endian else "<H", head, 16)[0]
    records_end += (head[0] - 1) * 512  # a byte offset in the file
    if (data_block - 1) * 512 < records_end:
        raise DataError(
            f"the header puts the data section at block {data_block} (byte "
            f"{max(0, data_block - 1) * 512}), inside the header or the parameters (which end at "
            f"byte {records_end}); a damaged file",
            path=path,
        )
    # Bytes per frame, at least: 16-bit integers unless the scale factor is negative (floats).
    sign_byte = {84: 3, 85: 1, 86: 0}[processor]
    value_size = 4 if head[12 + sign_byte] & 0x80 else 2
    frame_bytes = (4 * points + analogs) * value_size
    if last < 0xFFFF and last >= first and frame_bytes:
        held = max(0, size - (data_block - 1) * 512) // frame_bytes
        expected = last - first + 1
        if held < expected:
            raise DataError(
                f"the header says {expected} frames but the file holds only {held} (a "
                "truncated file?)",
                path=path,
            )
    return first, last
