"""Names of an MJCF file's bodies, sites and joints, as MuJoCo gives them.

An unnamed body is called ``body_<id>`` with MuJoCo's body id (first body = 1), an unnamed joint
``joint_<id>`` and an unnamed site ``site_<id>`` with MuJoCo's joint / site ids (0-based, in body
order, world sites first); should such a name be taken, ``_2``, ``_3``... is appended. Bodies and
sites share kinid's frame namespace, so a site named like a body is refused.
"""

from __future__ import annotations

from kinid.errors import ModelStructureError

__all__ = ["name_all"]


def name_all(bodies: list) -> None:
    """Name every body, site and joint of the reader's bodies (world first) in place.

    Raises:
        ModelStructureError: Duplicate names.
    """
    sites = [s for b in bodies for s in b.sites]
    joints = [j for b in bodies for j in b.joints]
    frame_names: dict[str, str] = {}  # name -> kind, across bodies and sites
    for kind, items in (("body", bodies[1:]), ("site", sites)):
        for item in items:
            name = (item.explicit if kind == "body" else item.attrs.get("name")) or None
            if name is None:
                continue
            if name in frame_names:
                other = frame_names[name]
                note = "" if other == kind else " (bodies and sites share kinid's frame names)"
                raise item.where.error(
                    f"duplicate name {name!r}: a {other} has it{note}", ModelStructureError
                )
            frame_names[name] = kind
            item.name = name
    joint_names: set[str] = set()
    for item in joints:
        name = item.attrs.get("name")
        if name:
            if name in joint_names:
                raise item.where.error(f"duplicate joint name {name!r}", ModelStructureError)
            joint_names.add(name)
            item.name = name
    taken = set(frame_names)
    for prefix, items, names in (
        ("body", bodies[1:], taken),
        ("site", sites, taken),
        ("joint", joints, joint_names),
    ):
        for index, item in enumerate(items, start=1 if prefix == "body" else 0):
            if not item.name:
                item.name = _fresh(f"{prefix}_{index}", names)
                names.add(item.name)
    bodies[0].name = "world"


def _fresh(name: str, taken: set[str]) -> str:
    if name not in taken:
        return name
    k = 2
    while f"{name}_{k}" in taken:
        k += 1
    return f"{name}_{k}"
