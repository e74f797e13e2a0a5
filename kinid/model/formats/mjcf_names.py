"""Names of an MJCF file's bodies, sites and joints, as MuJoCo gives them, as kinid frame names.

MuJoCo keeps one namespace per element type: a site may be named like a body (dm_control's
models do it all the time). kinid's frames (bodies and sites alike) share one namespace, so a site
whose name a body also has becomes the frame ``site:<name>``; every other body and site keeps its
own name. The site's own name stays in ``FrameSpec.attrs["mjcf_name"]`` for writing back.

An unnamed body is called ``body_<id>`` with MuJoCo's body id (first body = 1), an unnamed joint
``joint_<id>`` and an unnamed site ``site_<id>`` with MuJoCo's joint / site ids (0-based, in body
order, world sites first); should such a name be taken, ``_2``, ``_3``... is appended.
"""

from __future__ import annotations

from kinid.errors import ModelStructureError

__all__ = ["name_all", "SITE_PREFIX", "qualified_site_name"]

SITE_PREFIX = "site:"
"""Prefix of the frame name of a site that shares its name with a body."""


def qualified_site_name(name: str, body_names: set[str]) -> str:
    """The frame name of a site called ``name`` in a model whose bodies are ``body_names``."""
    return SITE_PREFIX + name if name in body_names else name


def name_all(bodies: list) -> None:
    """Name every body, site and joint of the reader's bodies (world first) in place.

    Sets ``item.name`` (the kinid frame or joint name) and, on sites, ``item.xml_name`` (the
    name written in the file, or None).

    Raises:
        ModelStructureError: Two bodies, two sites or two joints with one name.
    """
    sites = [s for b in bodies for s in b.sites]
    joints = [j for b in bodies for j in b.joints]
    body_names = _explicit(bodies[1:], lambda b: b.explicit, "body")
    site_names = _explicit(sites, lambda s: s.attrs.get("name") or None, "site")
    for body in bodies[1:]:
        body.name = body.explicit or ""
    taken = set(body_names)
    for site in sites:
        site.xml_name = site.attrs.get("name") or None
        site.name = qualified_site_name(site.xml_name, body_names) if site.xml_name else ""
        if site.name != site.xml_name and site.name in site_names:
            raise site.where.error(
                f"site {site.xml_name!r} shares its name with a body, so kinid calls it "
                f"{site.name!r}, which another site is named; rename one of them",
                ModelStructureError,
            )
        taken.add(site.name)
    taken.update(site_names)
    joint_names = _explicit(joints, lambda j: j.attrs.get("name") or None, "joint")
    for joint in joints:
        joint.name = joint.attrs.get("name") or ""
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


def _explicit(items: list, name_of, kind: str) -> set[str]:
    """The names given in the file to ``items`` (all of one element type), checked unique."""
    seen: set[str] = set()
    for item in items:
        name = name_of(item)
        if name is None:
            continue
        if name in seen:
            raise item.where.error(f"duplicate {kind} name {name!r}", ModelStructureError)
        seen.add(name)
    return seen


def _fresh(name: str, taken: set[str]) -> str:
    if name not in taken:
        return name
    k = 2
    while f"{name}_{k}" in taken:
        k += 1
    return f"{name}_{k}"
