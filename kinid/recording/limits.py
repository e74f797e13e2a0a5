"""Size limits of recording files, checked before anything large is read or allocated.

A recording is refused, quickly and with its size in the message, when the file, or what it
declares it holds, is larger than :data:`MAX_INPUT_BYTES` (512 MiB; set ``KINID_MAX_INPUT_MB``
to change it): a 2 GB CSV, an ``.npz`` whose members inflate to gigabytes, an ``.npy`` header
claiming 16e12 elements. Devices (``/dev/zero``) are refused; pipes are read up to the limit.
"""

from __future__ import annotations

import os
import stat
import sys
import zipfile
from pathlib import Path
from typing import BinaryIO

import numpy as np

from kinid.errors import DataError

__all__ = ["MAX_INPUT_BYTES", "max_input_bytes", "check_input_file", "read_bounded", "check_npz"]

MAX_INPUT_BYTES = 512 * 2**20
"""Default largest recording, on disk or as the arrays it declares (512 MiB)."""


def max_input_bytes() -> int:
    """:data:`MAX_INPUT_BYTES`, or ``KINID_MAX_INPUT_MB`` mebibytes when set."""
    text = os.environ.get("KINID_MAX_INPUT_MB", "").strip()
    try:
        return int(float(text) * 2**20) if text else MAX_INPUT_BYTES
    except OverflowError:  # "inf": no limit
        return sys.maxsize
    except ValueError:
        return MAX_INPUT_BYTES


def _size(nbytes: float) -> str:
    return f"{nbytes / 2**20:,.0f} MiB" if nbytes < 2**40 else f"{nbytes:.3g} bytes"


def _too_big(path: Path, what: str, nbytes: float) -> DataError:
    limit = max_input_bytes()
    return DataError(
        f"{what} {_size(nbytes)}, over the {_size(limit)} limit on recordings (set "
        "KINID_MAX_INPUT_MB to allow more, or split the recording)",
        path=path,
    )


def check_input_file(path: Path) -> None:
    """Refuse a device, or a regular file larger than the limit (by its size on disk).

    Raises:
        DataError: Naming the size and the limit.
    """
    info = path.stat()
    if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode):
        raise DataError("is a device, not a recording file", path=path)
    if stat.S_ISREG(info.st_mode) and info.st_size > max_input_bytes():
        raise _too_big(path, "the file is", info.st_size)


def read_bounded(path: Path) -> bytes:
    """The whole file, read up to the limit (a pipe or a growing file is cut off there).

    Raises:
        DataError: More bytes than the limit.
    """
    limit = max_input_bytes()
    with path.open("rb") as handle:
        data = handle.read(limit + 1)
    if len(data) > limit:
        raise _too_big(path, "the file holds more than", limit)
    return data


def check_npz(handle: BinaryIO, path: Path) -> None:
    """Refuse an archive whose members inflate past the limit or claim more than they hold.

    Reads only the zip directory and each member's ``.npy`` header.

    Raises:
        DataError: The total uncompressed size over the limit, or a member whose header
            declares an array larger than the member (or than the limit).
    """
    handle.seek(0)
    try:
        archive = zipfile.ZipFile(handle)
    except Exception:  # noqa: BLE001 - a damaged archive (NotImplementedError for a bad version...)
        handle.seek(0)
        return  # np.load says what is wrong with it
    with archive:
        members = archive.infolist()
        total = sum(m.file_size for m in members)
        if total > max_input_bytes():
            raise _too_big(path, "the archive inflates to", total)
        for member in members:  # np.load reads any member that starts with the npy magic
            try:
                with archive.open(member) as npy:
                    if npy.read(6) != b"\x93NUMPY":
                        continue
                    npy.seek(0)
                    version = np.lib.format.read_magic(npy)
                    header = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _fortran, dtype = header(npy, max_header_size=10_000)
                    start = npy.tell()
            except Exception:  # noqa: BLE001 - a damaged header: np.load names it
                continue
            claimed = float(np.prod([float(n) for n in shape])) * dtype.itemsize
            if claimed > max_input_bytes():
                raise _too_big(path, f"member {member.filename!r} declares an array of", claimed)
            if claimed > member.file_size - start:
                raise DataError(
                    f"member {member.filename!r} declares {_size(claimed)} "
                    f"({'x'.join(map(str, shape))} {dtype}) but holds "
                    f"{_size(member.file_size - start)}: the archive is damaged",
                    path=path,
                )
    handle.seek(0)
