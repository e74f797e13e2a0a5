"""Atomic file output: write to a temporary file in the same directory, then rename."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from kinid.errors import KinidError

__all__ = ["OutputExistsError", "atomic_write_text", "atomic_write_xml", "check_output_file"]


class OutputExistsError(KinidError):
    """The output path exists and overwriting was not requested."""


def check_output_file(path: str | Path, force: bool) -> None:
    """Refuse to overwrite ``path`` unless ``force``; refuse a directory in any case.

    Raises:
        OutputExistsError: ``path`` exists (and ``force`` is False) or is a directory.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a directory, expected a file path")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: exists; pass --force to overwrite")


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see either the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_xml(root, path: str | Path) -> None:
    """Write an lxml element tree, indented, with an XML declaration, atomically."""
    from lxml import etree

    etree.indent(root, space="  ")
    text = etree.tostring(root, xml_declaration=True, encoding="utf-8", pretty_print=True)
    atomic_write_text(path, text.decode("utf-8"))
