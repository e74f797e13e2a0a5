"""ROS packages found as ROS finds them, for ``$(find PKG)`` and ``package://PKG/...``.

A package is a folder holding a ``package.xml`` whose ``<name>`` is the package's name. Where
:class:`PackageFinder` looks, in this order (the first that has the package wins):

1. ``--package NAME=DIR`` (what the user typed beats what the environment says);
2. ``ROS_PACKAGE_PATH`` (ROS 1): each entry is a package or a folder searched for packages;
3. ``AMENT_PREFIX_PATH`` (ROS 2): ``PREFIX/share/NAME`` of each prefix;
4. the folders above the top-level file and the folders beside them (a workspace's ``src/``
   with the description package and its siblings), by ``package.xml``; and last an ancestor
   folder of that very name (a description shipped by pip, without ``package.xml``).

A package found nowhere is a :class:`kinid.errors.ModelFileError` of one line that names it and
every place looked in.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from kinid.errors import ModelFileError

__all__ = ["PackageFinder", "package_name", "MAX_CRAWL_DEPTH"]

MAX_CRAWL_DEPTH = 6
"""How deep below a ``ROS_PACKAGE_PATH`` entry packages are looked for (rospkg crawls too)."""
_SKIP = ("CATKIN_IGNORE", "COLCON_IGNORE", "AMENT_IGNORE")


def package_name(folder: Path) -> str | None:
    """The ``<name>`` of ``folder/package.xml``; None without one (or an unreadable one)."""
    manifest = folder / "package.xml"
    try:
        if not manifest.is_file():
            return None
        from lxml import etree

        root = etree.parse(str(manifest), etree.XMLParser(no_network=True)).getroot()
    except (OSError, ValueError, SyntaxError):
        return None
    name = root.findtext("name")
    return name.strip() if name else None


def _children(folder: Path) -> list[Path]:
    try:
        return sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    except OSError:
        return []


@dataclass
class PackageFinder:
    """Finds ROS packages for one model file (see the module docstring for the order).

    Attributes:
        start: The top-level file; its folders are searched last.
        given: ``--package NAME=DIR`` entries.
        found: Every package found so far, name → folder (report.json's ``packages``).
    """

    start: Path
    given: dict[str, str] = field(default_factory=dict)
    found: dict[str, str] = field(default_factory=dict)
    _crawled: dict[str, dict[str, Path]] = field(default_factory=dict, repr=False)

    def find(self, name: str) -> Path:
        """The folder of package ``name``.

        Raises:
            ModelFileError: Found nowhere; the message lists where kinid looked.
        """
        if name in self.found:
            return Path(self.found[name])
        folder = self._lookup(name)
        if folder is None:
            raise ModelFileError(
                f"ROS package {name!r} not found; looked in "
                f"{self.looked_in()}; give its folder with --package {name}=DIR"
            )
        self.found[name] = str(folder)
        return folder

    def resolve_uri(self, uri: str) -> Path:
        """The file a ``package://PKG/REST`` URI names (``file://`` and plain paths as they are)."""
        if uri.startswith("package://"):
            name, _, rest = uri[len("package://") :].partition("/")
            return self.find(name) / rest
        if uri.startswith("file://"):
            return Path(uri[len("file://") :])
        return Path(uri) if os.path.isabs(uri) else self.start.parent / uri

    def looked_in(self) -> str:
        """Where packages are looked for, in words (the not-found message's list)."""
        given = ", ".join(sorted(self.given)) or "none given"
        ros = os.environ.get("ROS_PACKAGE_PATH") or "unset"
        ament = os.environ.get("AMENT_PREFIX_PATH") or "unset"
        return (
            f"--package ({given}), ROS_PACKAGE_PATH ({ros}), AMENT_PREFIX_PATH ({ament} "
            f"+ /share/NAME), the folders above {self.start.parent} and beside them"
        )

    def _lookup(self, name: str) -> Path | None:
        if name in self.given:
            folder = Path(self.given[name]).expanduser()
            if not folder.is_dir():
                raise ModelFileError(f"--package {name}={self.given[name]}: no such folder")
            return folder.resolve()
        for entry in _entries("ROS_PACKAGE_PATH"):
            found = self._crawl(entry).get(name)
            if found is not None:
                return found
        for prefix in _entries("AMENT_PREFIX_PATH"):
            share = prefix / "share" / name
            marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / name
            if share.is_dir() and (marker.exists() or package_name(share) == name):
                return share
        return self._nearby(name)

    def _crawl(self, entry: Path) -> dict[str, Path]:
        key = str(entry)
        if key not in self._crawled:
            packages: dict[str, Path] = {}
            frontier = [(entry, 0)]
            while frontier:
                folder, depth = frontier.pop(0)
                if any((folder / skip).exists() for skip in _SKIP):
                    continue
                name = package_name(folder)
                if name is not None:
                    packages.setdefault(name, folder)
                    continue  # packages do not nest
                if depth < MAX_CRAWL_DEPTH:
                    frontier.extend((child, depth + 1) for child in _children(folder))
            self._crawled[key] = packages
        return self._crawled[key]

    def _nearby(self, name: str) -> Path | None:
        ancestors = list(self.start.resolve().parents)
        for folder in ancestors:
            if package_name(folder) == name:
                return folder
            if folder.parent == folder:
                break  # the filesystem root: its children are not a workspace
            for child in _children(folder):
                if package_name(child) == name:
                    return child
        for folder in ancestors:
            if folder.name == name:
                return folder
        return None


def _entries(variable: str) -> list[Path]:
    text = os.environ.get(variable, "")
    return [Path(part) for part in text.split(os.pathsep) if part.strip()]
