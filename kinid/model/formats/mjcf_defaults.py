"""MJCF files, ``<include>`` expansion and ``<default>`` classes.

:class:`MjcfSource` parses the main file and every included one with lxml, keeping line numbers.
``<include file="...">`` is replaced by the children of the included file's root element; as in
MuJoCo, the file name is resolved against the directory of the *main* model file, also for
includes nested in included files, and a file may be included only once (so an include bomb, a
file including the next twice, 21 levels deep, is refused at its second include instead of being
expanded 2^21 times).

:class:`DefaultClasses` holds the ``<default>`` tree: the top-level ``<default>`` is class
``main`` (unless it names another class), a nested ``<default class="c">`` starts from a copy of
its parent class and overrides what it sets. An element uses its ``class`` attribute, else the
``childclass`` of the nearest enclosing body or frame that has one, else the top-level class.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from lxml import etree

from kinid.errors import ModelFileError, ModelStructureError
from kinid.model.formats.mjcf_orientation import Compiler, Where, parse_floats

__all__ = ["MjcfSource", "DefaultClasses", "describe", "joint_limits", "parse_bool"]

_PARSER = etree.XMLParser(remove_comments=True, remove_pis=True, resolve_entities=False)


def describe(element: etree._Element) -> str:
    """Short description of an element: ``<joint name="j1">``, ``<include file="a.xml">``."""
    for key in ("name", "file", "class", "joint1"):
        if key in element.attrib:
            return f'<{element.tag} {key}="{element.get(key)}">'
    return f"<{element.tag}>"


class MjcfSource:
    """The main MJCF file and the files it includes.

    Args:
        path: The main model file.

    Raises:
        ModelFileError: The main file is unreadable or not well-formed XML (with the line).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.base_dir = path.parent
        self.root = self._parse(path, None)
        self._included: dict[Path, Where] = {}  # each file once, as MuJoCo requires

    def where(self, element: etree._Element, path: Path) -> Where:
        """Location of ``element`` of file ``path``."""
        return Where(path, describe(element), element.sourceline)

    def _parse(self, path: Path, include: Where | None) -> etree._Element:
        try:
            tree = etree.parse(str(path), _PARSER)
        except etree.XMLSyntaxError as exc:
            msg = exc.msg if getattr(exc, "msg", None) else str(exc)
            raise ModelFileError(f"malformed XML: {msg}", path=path, line=exc.lineno) from None
        except OSError as exc:
            if include is not None:
                raise include.error(f"cannot read included file {str(path)!r}: {exc}") from None
            raise ModelFileError(f"cannot read file: {exc}", path=path) from None
        return tree.getroot()

    def children(
        self, element: etree._Element, path: Path, _stack: tuple[Path, ...] = ()
    ) -> Iterator[tuple[etree._Element, Path]]:
        """The child elements of ``element`` (of file ``path``) with ``<include>`` expanded.

        Yields:
            ``(child, file of the child)`` in document order.

        Raises:
            ModelFileError: An included file is missing, malformed, or includes itself.
        """
        for child in element:
            if not isinstance(child.tag, str):
                continue
            if child.tag != "include":
                yield child, path
                continue
            where = self.where(child, path)
            name = child.get("file")
            if not name:
                raise where.error("<include> needs a file attribute")
            target = (self.base_dir / name).resolve()
            if target in _stack or target == self.path.resolve():
                raise where.error(f"file {name!r} includes itself", ModelStructureError)
            if target in self._included:
                first = self._included[target].context()
                raise where.error(
                    f"file {name!r} is included a second time (first at {first}); MuJoCo "
                    "refuses that too, and it is how an include bomb grows",
                    ModelStructureError,
                )
            self._included[target] = where
            if not target.is_file():
                raise where.error(
                    f"included file {name!r} not found (looked for {str(target)!r}, relative to "
                    f"the directory of the main model file)"
                )
            root = self._parse(target, where)
            yield from self.children(root, target, (*_stack, target))


class DefaultClasses:
    """Resolved ``<default>`` classes: class name → element tag → attributes."""

    def __init__(self) -> None:
        self.classes: dict[str, dict[str, dict[str, str]]] = {}
        self.root = "main"

    def add_section(self, element: etree._Element, path: Path, source: MjcfSource) -> None:
        """Read a top-level ``<default>`` element and its nested classes.

        Raises:
            ModelStructureError: A nested class without a name, a class defined twice.
        """
        name = element.get("class", "main")
        if not self.classes:
            self.root = name
        self._add(element, path, source, name, {})

    def _add(
        self,
        element: etree._Element,
        path: Path,
        source: MjcfSource,
        name: str,
        inherited: dict[str, dict[str, str]],
    ) -> None:
        where = source.where(element, path)
        if name in self.classes and name != self.root:
            raise where.error(f"default class {name!r} is defined twice", ModelStructureError)
        own = self.classes.setdefault(name, {tag: dict(a) for tag, a in inherited.items()})
        nested = []
        for child, child_path in source.children(element, path):
            if child.tag == "default":
                nested.append((child, child_path))
            else:
                own.setdefault(child.tag, {}).update(child.attrib)
        for child, child_path in nested:
            child_name = child.get("class")
            if not child_name:
                raise source.where(child, child_path).error(
                    "a nested <default> needs a class attribute", ModelStructureError
                )
            self._add(child, child_path, source, child_name, own)

    def check(self, name: str, where: Where) -> str:
        """Return ``name`` if it is a defined class.

        Raises:
            ModelStructureError: Unknown class; the message lists the defined ones.
        """
        if name not in self.classes and name != self.root:
            known = ", ".join(sorted(self.classes)) or "(none)"
            raise where.error(
                f"unknown default class {name!r}; defined classes: {known}", ModelStructureError
            )
        return name

    def attrs(self, tag: str, class_name: str) -> dict[str, str]:
        """Default attributes of element ``tag`` in class ``class_name`` (a copy)."""
        return dict(self.classes.get(class_name, {}).get(tag, {}))


def parse_bool(text: str | None, name: str, where: Where) -> bool:
    """Read an MJCF boolean (``true``/``false``).

    Raises:
        ModelFileError: Any other value.
    """
    if text not in ("true", "false"):
        raise where.error(f"{name}={text!r}; expected 'true' or 'false'")
    return text == "true"


def joint_limits(
    attrs: dict[str, str], compiler: Compiler, where: Where, angular: bool
) -> tuple[float, float] | None:
    """A joint's limits after defaults, or None when it is not limited.

    ``limited="auto"`` (the default) means limited when a ``range`` is given, here or in the
    joint's class, provided ``<compiler autolimits="true">`` (MuJoCo's default; with autolimits
    off MuJoCo refuses the combination, and so does this reader). Angular ranges are converted to
    radians.

    Raises:
        ModelFileError: A bad ``limited`` value, a range without limited under
            ``autolimits="false"``, a limited joint with ``range[0] >= range[1]``.
    """
    limited = attrs.get("limited", "auto")
    if limited not in ("true", "false", "auto"):
        raise where.error(f"limited={limited!r}; expected 'true', 'false' or 'auto'")
    if limited == "auto":
        if "range" in attrs and not compiler.autolimits:
            raise where.error(
                'joint has range but not limited; set <compiler autolimits="true"> or '
                'limited="true"/"false"'
            )
        limited = "true" if "range" in attrs else "false"
    if limited == "false":
        return None
    lo, hi = parse_floats(attrs.get("range", "0 0"), 2, "range", where)
    if not lo < hi:
        raise where.error(f"limited joint needs range[0] < range[1]; got {lo} {hi}")
    if angular:
        lo, hi = compiler.angle(float(lo)), compiler.angle(float(hi))
    return float(lo), float(hi)
