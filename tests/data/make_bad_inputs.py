"""Make the generated files of ``tests/data/bad/``: bad inputs that are not plain text.

Run ``.venv/bin/python tests/data/make_bad_inputs.py`` (needs the test and ros extras) to rewrite
them; the text files of the corpus are written by hand. ``tests/test_bad_inputs.py`` reads every
file of the corpus and says what each one is.
"""

from __future__ import annotations

import io
import json
import shutil
import struct
import sys
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BAD = HERE / "bad"
REPO = HERE.parents[1]
sys.path.insert(0, str(REPO))

from tests.test_rosbag import POSE, Bag, _message  # noqa: E402


class _Getpid:
    """Pickles as a call of ``os.getpid`` (harmless, but code the file would run)."""

    def __reduce__(self):
        import os

        return os.getpid, ()


def npz_lying_header(path: Path) -> None:
    """An ``.npz`` whose member's header claims a 4e12 × 4 × 4 array and holds 128 bytes."""
    member = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": (4_000_000_000_000, 4, 4)}
    np.lib.format.write_array_header_2_0(member, header)
    member.write(b"\0" * 128)
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("hand.npy", member.getvalue())


def npy_pickled_code(path: Path) -> None:
    """An object ``.npy`` (a dict of arrays, as ``np.save`` writes one) whose pickle calls code."""
    np.save(path, np.array({"hand": np.eye(4)[None], "time": _Getpid()}), allow_pickle=True)


def c3d_bad_parameter(path: Path) -> None:
    """``tiny.c3d`` with the ``POINT:FRAMES`` record claiming 173 dimensions (crashed ezc3d)."""
    data = bytearray((HERE / "tiny.c3d").read_bytes())
    position = (data[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    while True:
        length = abs(int.from_bytes(data[position : position + 1], "little", signed=True))
        number = int.from_bytes(data[position + 1 : position + 2], "little", signed=True)
        label = data[position + 2 : position + 2 + length].decode()
        at = position + 2 + length
        if number < 0:
            groups[-number] = label
        elif groups.get(number) == "POINT" and label == "FRAMES":
            data[at + 3] = 173  # its dimension count
            break
        position = at + int.from_bytes(data[at : at + 2], "little", signed=True)
    path.write_bytes(bytes(data))


def _flange(n: int = 50) -> Bag:
    bag = Bag()
    for k in range(n):
        bag.pose("/flange", POSE, k / 10, (k / 10, 0, 0))
    return bag


def _storage(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))


def ros1_truncated(path: Path) -> None:
    """A ROS 1 ``.bag`` of 50 poses cut at half its size (a copy that did not finish)."""
    scratch = path.with_name("scratch.bag")
    _flange().write(scratch, "ros1")
    data = scratch.read_bytes()
    scratch.unlink()
    path.write_bytes(data[: len(data) // 2])


def mcap_bad_crc(path: Path) -> None:
    """A ROS 2 MCAP bag whose first chunk's CRC does not match its records."""
    _flange().write(path, "mcap")
    storage = _storage(path)
    data = bytearray(storage.read_bytes())
    at = 8
    while data[at] != 0x06:  # the first chunk record
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    crc = struct.unpack_from("<I", data, at + 9 + 24)[0]
    struct.pack_into("<I", data, at + 9 + 24, crc ^ 0xDEADBEEF)
    storage.write_bytes(bytes(data))


def mcap_cdr_garbage(path: Path) -> None:
    """A ROS 2 MCAP bag of 5 poses and one PoseStamped whose CDR payload is garbage."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    fields = {"xyz": (0, 0, 0), "angle": 0.0, "frame": "world", "child": None}
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        flange = writer.add_connection("/flange", POSE, typestore=store)
        for k in range(5):
            message = _message(store, POSE, k / 10, fields)
            writer.write(flange, k * 10**8, store.serialize_cdr(message, POSE))
        writer.write(flange, 5 * 10**8, b"\x00\x01\x00\x00garbage")


def bag_without_storage(path: Path) -> None:
    """A ROS 2 bag directory whose storage file is gone (only ``metadata.yaml`` left)."""
    _flange().write(path, "sqlite3")
    _storage(path).unlink()


def checkpoint_format_1(path: Path) -> None:
    """A run directory whose ``checkpoint.pt`` is of format 1, written by kinid 0.0.9."""
    import torch

    path.mkdir()
    (path / "run.json").write_text(json.dumps({"robot": "r.urdf", "data": "d.npz"}) + "\n")
    state = {"format": 1, "versions": {"kinid": "0.0.9", "torch": "2.2.0", "numpy": "1.26"}}
    torch.save(state, path / "checkpoint.pt")


MAKERS = {
    "lying_header.npz": npz_lying_header,
    "pickled_code.npy": npy_pickled_code,
    "parameter_dims.c3d": c3d_bad_parameter,
    "truncated.bag": ros1_truncated,
    "bag_bad_crc": mcap_bad_crc,
    "bag_cdr_garbage": mcap_cdr_garbage,
    "bag_without_storage": bag_without_storage,
    "run_checkpoint_format_1": checkpoint_format_1,
}
"""Corpus entry → the function that writes it."""


def main() -> None:
    """Rewrite every generated entry of the corpus."""
    for name, make in MAKERS.items():
        target = BAD / name
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
        make(target)
        print(target.relative_to(REPO))


if __name__ == "__main__":
    main()
