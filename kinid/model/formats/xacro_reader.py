"""xacro reader: a ``.urdf.xacro`` / ``.xacro`` file expanded, then read as the URDF it expands to.

:func:`read_xacro` expands the file (:func:`kinid.model.formats.xacro_expand.expand_xacro`) with
the arguments and packages of :func:`xacro_options` and reads the expansion with
:func:`kinid.model.formats.urdf_reader.read_urdf`; an error of the URDF reader names the xacro
line the element at fault came from. The spec's source is the xacro file, so an identified model
is written as a URDF (the expansion with the identified changes) and ``report.json``'s model
section records, under ``xacro`` (:func:`xacro_record`), the file, its arguments, the packages
found and the digest of every file read (:func:`xacro_digest`), to repeat the run.

The arguments and ``--package`` folders come from :func:`xacro_options` (what
:func:`kinid.load_robot` was given), else from the environment variables :data:`ARGS_ENV` and
:data:`PACKAGES_ENV` (JSON objects; the CLI sets them for its worker processes).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from kinid.errors import ModelFileError
from kinid.model.formats.xacro_expand import expand_xacro
from kinid.model.formats.xacro_packages import PackageFinder

if TYPE_CHECKING:
    from kinid.model.spec import ModelSpec

__all__ = [
    "ARGS_ENV",
    "PACKAGES_ENV",
    "XACRO",
    "XACRO_SUFFIXES",
    "read_xacro",
    "xacro_options",
    "current_xacro_options",
    "xacro_record",
    "xacro_digest",
]

XACRO = "xacro"
"""Key of the xacro record in a spec's ``attrs`` and in report.json's ``model``."""
XACRO_SUFFIXES = (".urdf.xacro", ".xacro")
"""File endings of xacro files."""
ARGS_ENV = "KINID_XACRO_ARGS"
"""Environment variable: the xacro arguments, a JSON object NAME → VALUE."""
PACKAGES_ENV = "KINID_PACKAGES"
"""Environment variable: the ``--package`` folders, a JSON object NAME → DIR."""

_OPTIONS: contextvars.ContextVar[tuple[dict, dict] | None] = contextvars.ContextVar(
    "kinid_xacro_options", default=None
)


@contextlib.contextmanager
def xacro_options(args: dict[str, str] | None = None, packages: dict[str, str] | None = None):
    """Within: xacro files expand with ``args`` and find ``packages`` (NAME → DIR) first."""
    token = _OPTIONS.set((dict(args or {}), dict(packages or {})))
    try:
        yield
    finally:
        _OPTIONS.reset(token)


def current_xacro_options() -> tuple[dict[str, str], dict[str, str]]:
    """The arguments and ``--package`` folders in force (:func:`xacro_options`, else the env).

    Raises:
        ModelFileError: :data:`ARGS_ENV` or :data:`PACKAGES_ENV` is not a JSON object of strings.
    """
    options = _OPTIONS.get()
    if options is not None:
        return options
    return _env_object(ARGS_ENV), _env_object(PACKAGES_ENV)


def _env_object(name: str) -> dict[str, str]:
    text = os.environ.get(name, "").strip()
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise ModelFileError(f"{name} must be a JSON object of strings, got {text[:60]!r}")
    return value


def read_xacro(path: str | Path) -> ModelSpec:
    """Expand a xacro file and read the URDF it expands to.

    Raises:
        ModelFileError: The expansion fails (one line naming the xacro file and line), an
            argument given is not one the files declare, or the URDF it expands to is bad (the
            line is that of the xacro element the bad URDF element came from).
        ModelStructureError: The expanded URDF's tree is bad (as for a URDF).
    """
    from kinid.model.formats.urdf_reader import read_urdf

    path = Path(path)
    args, packages = current_xacro_options()
    finder = PackageFinder(start=path.resolve(), given=packages)
    expansion = expand_xacro(path, args, finder)
    unknown = sorted(set(args) - expansion.declared)
    if unknown:
        declared = ", ".join(sorted(expansion.declared)) or "none"
        raise ModelFileError(
            f"--xacro-arg {unknown[0]}: not an argument the file declares (<xacro:arg>); "
            f"its arguments: {declared}",
            path=path,
        )
    text = expansion.document.toprettyxml(indent="  ")
    stem = path.name[: -len(".xacro")] if path.name.endswith(".xacro") else path.stem
    if not stem.endswith(".urdf"):
        stem += ".urdf"
    with tempfile.TemporaryDirectory(prefix="kinid-xacro-") as folder:
        expanded = Path(folder) / stem
        expanded.write_text(text, encoding="utf-8")
        try:
            spec = read_urdf(expanded)
        except ModelFileError as exc:
            raise _in_xacro(exc, expanded, expansion.document, path) from None
    spec.source = str(path)
    spec.attrs[XACRO] = {
        "file": str(path),
        "file_abs": str(path.resolve()),
        "args": dict(args),
        "arg_values": {k: expansion.args[k] for k in sorted(expansion.args)},
        "packages": dict(sorted(expansion.packages.items())),
        "package_options": dict(packages),
        "files": expansion.files,
        "digest": xacro_digest(expansion.files),
    }
    return spec


def xacro_digest(files: list[str]) -> str:
    """SHA-256 over the xacro and every file it included: lines ``PATH NUL SHA-256``, in order."""
    digest = hashlib.sha256()
    for name in files:
        try:
            content = hashlib.sha256(Path(name).read_bytes()).hexdigest()
        except OSError:
            content = "missing"
        digest.update(f"{name}\0{content}\n".encode())
    return digest.hexdigest()


def xacro_record(model) -> dict | None:
    """The xacro record of a model (or spec) read from a xacro file; None for any other."""
    attrs = getattr(model, "attrs", None)
    if attrs is None:
        attrs = getattr(model, "_spec_attrs", {})
    record = attrs.get(XACRO)
    return dict(record) if isinstance(record, dict) else None


def _in_xacro(exc: ModelFileError, expanded: Path, document, xacro: Path) -> ModelFileError:
    """The URDF reader's error on the expansion, placed at the xacro line it came from."""
    from lxml import etree

    reason = exc.reason.replace(str(expanded), str(xacro))
    loc = None
    if exc.line is not None:
        try:
            parsed = etree.parse(str(expanded)).getroot()
            ours = document.documentElement.getElementsByTagName("*")
            lines = [e.sourceline for e in parsed.iter() if isinstance(e.tag, str)][1:]
            index = lines.index(exc.line)
            loc = getattr(ours[index], "_kinid_loc", None)
        except (etree.XMLSyntaxError, ValueError, IndexError):
            loc = None
        if exc.line == 1 or (loc is None and exc.line is not None):
            loc = getattr(document.documentElement, "_kinid_loc", None)
    path, line = loc if loc is not None else (str(xacro), None)
    kind = type(exc)
    return kind(
        f"{reason} (in the URDF {xacro.name} expands to)", path=path, line=line, element=exc.element
    )
