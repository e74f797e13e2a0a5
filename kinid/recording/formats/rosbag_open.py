"""How the ``rosbag`` format opens a bag: which path is the bag, and rosbags' reader for it.

A ROS 2 bag is its directory (with ``metadata.yaml``), or the ``.db3`` / ``.mcap`` file in it;
a ROS 1 bag is its ``.bag`` file. rosbags' ROS 1 reader indexes every message of every topic when
it opens a bag (about 170 bytes each, before a message is read: 850 MB for 5 million messages of
a topic kinid does not read). The reader made here keeps the index of the message types kinid
reads only and takes the other topics' counts from the bag's chunk records, as ``rosbag info``
does; a ROS 2 bag's storage filters the topics itself.
"""

from __future__ import annotations

import inspect
from collections import Counter
from collections.abc import Collection
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Reader as Reader1

__all__ = ["bag_location", "opened"]


def bag_location(path: Path) -> Path | None:
    """The bag to open for ``path`` (a ``.bag`` file, a ROS 2 bag directory or a file in one)."""
    if path.is_dir():
        return path if (path / "metadata.yaml").is_file() else None
    if path.suffix.lower() == ".bag":
        return path
    if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return None


class _Dropped:
    """A list that keeps nothing: the index of a connection that is not read."""

    def append(self, entry: object) -> None:
        """Drop ``entry``."""


class _Skipping:
    """rosbags' index being built, where the connections in ``unread`` index nothing."""

    def __init__(self, indexes: dict, unread: set[int]) -> None:
        self.indexes, self.unread = indexes, unread

    def __getitem__(self, connection: int) -> list | _Dropped:
        return _Dropped() if connection in self.unread else self.indexes[connection]


def _ros1_reader(bag: Path, read: Collection[str]) -> Reader1:
    """The ROS 1 reader of ``bag``: indexes the connections of the ``read`` types only.

    It is rosbags' own reader where rosbags' index reading is not the one this was written
    against (``read_index_data(pos, indexes)``).
    """
    from rosbags.rosbag1 import Reader

    hook = getattr(Reader, "read_index_data", None)
    if hook is None or list(inspect.signature(hook).parameters) != ["self", "pos", "indexes"]:
        return Reader(bag)

    class KeptIndexReader(Reader):
        """Indexes the messages of the read types; counts the others from the chunk infos."""

        unread: set[int] | None = None

        def read_index_data(self, pos: int, indexes: dict) -> None:
            """Index one chunk's messages of one connection, or drop them if it is not read."""
            if self.unread is None:  # the connections are read before the indexes
                self.unread = {c.id for c in self.connections if c.msgtype not in read}
            super().read_index_data(pos, _Skipping(indexes, self.unread))  # type: ignore[arg-type]

        def open(self) -> None:
            """Open the bag; the unread connections keep their message counts."""
            super().open()
            counts: Counter[int] = Counter()
            for chunk in self.chunk_infos:
                counts.update(chunk.connection_counts)
            self.connections = [
                c if c.msgtype in read else c._replace(msgcount=counts.get(c.id, 0))
                for c in self.connections
            ]

    return KeptIndexReader(bag)


def opened(bag: Path, read: Collection[str]) -> AnyReader:
    """The ``AnyReader`` (rosbags') of ``bag`` (see :func:`bag_location`), to be entered.

    A directory is read as a ROS 2 bag whatever its name (AnyReader takes a directory
    ``cal.bag`` for a ROS 1 file); a ROS 1 bag is indexed for the ``read`` types only.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    if bag.is_dir() and not reader.is2:
        from rosbags.rosbag2 import Reader

        reader.is2, reader.readers = True, [Reader(bag)]
    elif not reader.is2:
        reader.readers = [_ros1_reader(bag, read)]
    return reader
