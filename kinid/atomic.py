"""Atomic file output: every file kinid writes goes to a temporary file first, then is renamed.

:func:`atomic_write` is the one implementation: a temporary file in the target's directory is
filled, flushed and fsynced, then renamed over the target (and the directory fsynced), so a
reader, a crash or a kill sees either the old file or the whole new one; on any error, or
Ctrl-C, the temporary file is removed. :func:`atomic_write_bytes`, :func:`atomic_write_text`,
:func:`atomic_write_xml` and :func:`atomic_write_path` (for writers that want a path) are built
on it; :func:`replace_dir_atomically` does the same for a whole directory.
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from kinid.errors import KinidError

__all__ = [
    "OutputExistsError",
    "WriteError",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_path",
    "atomic_write_text",
    "atomic_write_xml",
    "check_output_file",
    "current_umask",
    "fill_dir_in_place",
    "must_fill_in_place",
    "fsync_dir",
    "fsync_file",
    "replace_dir_atomically",
]


class OutputExistsError(KinidError):
    """The output path exists and overwriting was not requested."""


class WriteError(KinidError, OSError):
    """A file could not be written (a full disk, a read-only file system, no permission).

    The message names the file, the system's reason and, for a full disk, the space left. It is
    an ``OSError`` too, so handlers written for the system's error still catch it.
    """

    @classmethod
    def of(cls, path: Path, exc: BaseException, written: int | None = None) -> WriteError:
        """The error for a failed write of ``path`` (``written``: bytes it had when it failed)."""
        if isinstance(exc, OSError):
            reason = exc.strerror or str(exc)
            full = exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC))
        else:  # torch.save's "enforce fail at inline_container.cc ... file write failed"
            reason, full = "the write failed", True
        free = _free_space(path.parent)
        space = f"; {free} free on its file system" if free is not None and full else ""
        if full and written:  # it needs at least that much, and more
            space += f", and the file needed more than the {_amount(written)} written of it"
        what = "the previous file, if any, is left as it was"
        error = cls(f"{path}: cannot write it: {reason}{space} ({what})")
        error.path, error.reason = path, reason + space
        return error


def _amount(nbytes: int) -> str:
    if nbytes < 1024:
        return f"{nbytes} bytes"
    return f"{nbytes / 2**20:,.1f} MiB" if nbytes >= 2**20 else f"{nbytes / 1024:,.0f} kB"


def _free_space(directory: Path) -> str | None:
    for folder in (directory, *directory.parents):
        try:
            return _amount(shutil.disk_usage(folder).free)
        except OSError:
            continue
    return None


def _torch_write_failure(exc: BaseException) -> bool:
    """Whether ``exc`` is torch.save's report of a failed write (it raises RuntimeError)."""
    text = str(exc)
    return isinstance(exc, RuntimeError) and (
        "inline_container" in text or "PytorchStreamWriter" in text or "file write failed" in text
    )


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


def fsync_file(path: str | Path) -> None:
    """Flush a written file's content to the disk."""
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def fsync_dir(directory: str | Path) -> None:
    """Flush a directory's entries (a rename in it) to the disk, where the system allows it."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not supported here (Windows): the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_path(path: str | Path, write: Callable[[Path], None]) -> None:
    """Write ``path`` through ``write(temporary path)``, so that it is never half-written.

    ``write`` creates the file at the temporary path it is given (a hidden ``.NAME.*.tmp`` next
    to ``path``, with ``path``'s suffix); it is fsynced and renamed over ``path``. Parent
    directories are created. On any error, or Ctrl-C, the temporary file is removed and ``path``
    is left as it was; a kill leaves at most the temporary file.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=f"{path.suffix}.tmp", dir=path.parent
        )
    except OSError as exc:
        raise WriteError.of(path, exc) from None
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        if tmp.exists():  # mkstemp made it 0600: the umask's mode, or the replaced file's
            mode = path.stat().st_mode & 0o777 if path.exists() else 0o666 & ~current_umask()
            os.chmod(tmp, mode)
        fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            written = tmp.stat().st_size
        except OSError:
            written = None
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) or _torch_write_failure(exc):
            raise WriteError.of(path, exc, written) from None
        raise
    fsync_dir(path.parent)


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> None:
    """Write ``path`` through ``write(handle)`` (a binary file), so that it is never half-written.

    See :func:`atomic_write_path`; here the temporary file is opened for ``write``.
    """

    def fill(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            write(handle)

    atomic_write_path(path, fill)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    atomic_write(path, lambda handle: handle.write(data))


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_xml(root, path: str | Path, check: Callable[[Path], None] | None = None) -> None:
    """Write an lxml element tree, indented, with an XML declaration, atomically.

    ``check(temporary file)``, when given, runs before the rename: what it raises leaves
    ``path`` as it was.
    """
    from lxml import etree

    etree.indent(root, space="  ")
    text = etree.tostring(root, xml_declaration=True, encoding="utf-8", pretty_print=True)

    def write(tmp: Path) -> None:
        tmp.write_bytes(text)
        if check is not None:
            check(tmp)

    atomic_write_path(path, write)


def current_umask() -> int:
    """The process's umask.

    Read from ``/proc/self/status`` where there is one: reading it with ``os.umask`` means
    setting it for a moment, a race with the new files of other threads.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_IN_PLACE_ERRORS = {errno.EBUSY, errno.EINVAL, errno.EXDEV, errno.EPERM, errno.EACCES}
"""Why a directory cannot be renamed away: in use (the working directory), a mount point..."""


def must_fill_in_place(directory: Path) -> bool:
    """Whether an existing ``directory`` cannot be replaced by a rename.

    A mount point (a Docker volume) cannot be renamed, nor can the working directory or one of
    its ancestors sensibly be.
    """
    if not directory.is_dir():
        return False
    resolved = directory.resolve()
    cwd = Path.cwd().resolve()
    return os.path.ismount(resolved) or resolved == cwd or resolved in cwd.parents


def replace_dir_atomically(out_dir: str | Path, fill: Callable[[Path], None]) -> None:
    """Fill a staging directory with ``fill(staging)``, then rename it to ``out_dir``.

    The staging directory is hidden next to ``out_dir``; its files are fsynced before the
    rename. An existing ``out_dir`` is replaced as a whole (the caller checked ``--force``); on
    any error, or Ctrl-C, the staging directory is removed and ``out_dir`` is left as it was.
    The directory and files get the modes the umask gives (not ``mkdtemp``'s 0700).

    A symlink to a directory stays a symlink: its target is what is filled. A directory that
    cannot be renamed away (a mount point, the working directory, or a rename the system
    refuses) is filled in place (:func:`fill_dir_in_place`).
    """
    out_dir = Path(out_dir)
    if out_dir.is_symlink() and out_dir.is_dir():
        out_dir = out_dir.resolve()
    if must_fill_in_place(out_dir):
        fill_dir_in_place(out_dir, fill, replace=True)
        return
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".tmp", dir=out_dir.parent))
    try:
        os.chmod(staging, 0o777 & ~current_umask())
        fill(staging)
        for path in staging.rglob("*"):
            if path.is_file():
                fsync_file(path)
        old = None
        if out_dir.exists():
            # a fresh name: a leftover of a killed run (same PID in a container) cannot block it
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old-", dir=out_dir.parent))
            try:
                os.replace(out_dir, old)
            except OSError as exc:
                old.rmdir()
                if exc.errno not in _IN_PLACE_ERRORS:
                    raise
                _move_in(staging, out_dir, replace=True)
                shutil.rmtree(staging, ignore_errors=True)
                fsync_dir(out_dir)
                return
        os.replace(staging, out_dir)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    fsync_dir(out_dir.parent)


def fill_dir_in_place(
    out_dir: str | Path, fill: Callable[[Path], None], replace: bool = False
) -> None:
    """Fill a staging directory inside ``out_dir``, then rename its files into ``out_dir``.

    Each file is replaced atomically; ``report.json`` is renamed last, so a directory with a
    ``report.json`` holds every output file. With ``replace``, the directory's other entries are
    removed first (the caller checked ``--force``).
    """
    out_dir = Path(out_dir)
    staging = Path(tempfile.mkdtemp(prefix=".final.", suffix=".tmp", dir=out_dir))
    try:
        fill(staging)
        _move_in(staging, out_dir, replace=replace)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    fsync_dir(out_dir)


def _move_in(staging: Path, out_dir: Path, replace: bool) -> None:
    """Move ``staging``'s entries into ``out_dir``, ``report.json`` last, fsynced first.

    With ``replace``, the directory's old ``report.json`` goes first (it no longer looks
    finished) and its other old entries last, once every new file is in. A move across file
    systems (a bind mount) copies.
    """
    names = sorted(p.name for p in staging.iterdir())
    for name in names:
        if (staging / name).is_file():
            fsync_file(staging / name)
    if replace:
        (out_dir / "report.json").unlink(missing_ok=True)
    names.sort(key=lambda name: name == "report.json")
    for name in names:
        target = out_dir / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        try:
            os.replace(staging / name, target)
        except OSError as exc:
            if exc.errno != errno.EXDEV:
                raise
            shutil.move(str(staging / name), str(target))
    if replace:
        for entry in out_dir.iterdir():
            if entry.name in names or entry.resolve() == staging.resolve():
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
