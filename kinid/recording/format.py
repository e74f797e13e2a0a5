"""The recording-format abstraction every recording reader/writer plugin implements.

A recording format is a subclass of :class:`RecordingFormat`, registered by a plugin through the
``register_recording_formats`` hook (``register(cls)``). ``kinid identify --data FILE`` picks the
format by ``--format NAME`` or by the file's suffix; ``kinid plugins`` lists it as
``recording-format NAME``.
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from kinid.errors import ConfigError

if TYPE_CHECKING:
    from kinid.recording.recording import Recording

__all__ = ["RecordingFormat"]


class RecordingFormat(abc.ABC):
    """Base class of recording file formats.

    Subclasses set :attr:`name`, :attr:`suffixes` and :attr:`description`, implement
    :meth:`read`, and implement :meth:`write` when the format can be written. Instances hold no
    state: the registry makes one per use.
    """

    name: ClassVar[str]
    """Registry key, the value of ``--format`` (lower case)."""
    suffixes: ClassVar[tuple[str, ...]] = ()
    """File-name endings that select this format, lower case with the dot (``(".csv",)``)."""
    description: ClassVar[str] = ""
    """One line shown by ``kinid plugins`` and in error messages."""
    size_limited: ClassVar[bool] = True
    """Whether a file larger than the limit on recordings (:mod:`kinid.recording.limits`) is
    refused before reading; False for a format read piece by piece (ROS bags)."""

    @abc.abstractmethod
    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> Recording:
        """Read ``path`` into a recording in metres.

        Args:
            path: The file.
            allow_pickle: Whether pickled content may be unpickled (restricted; see ``.npy``).
            units: When given, overrides the file's own length unit (``mm``, ``m``...).

        Raises:
            DataError: The content is not a valid recording of this format (name the file and,
                where known, the line, column or body at fault). ``OSError`` may pass through.
        """

    def write(self, recording: Recording, path: Path) -> None:
        """Write ``recording`` to ``path`` atomically (formats that can be written override this).

        Raises:
            ConfigError: The format is read-only.
        """
        raise ConfigError(f"recording format {self.name!r} is read-only")

    @classmethod
    def can_write(cls) -> bool:
        """Whether the format overrides :meth:`write`."""
        return cls.write is not RecordingFormat.write

    def sniff(self, path: Path) -> bool | None:
        """For a suffix several formats share (``.csv``): whether ``path`` is in this format.

        Returns:
            True or False after a cheap look at the file; None (the default) for "cannot tell".
            Where several formats match a suffix, one that says True wins over those that say
            None, which win over those that say False.
        """
        return None
