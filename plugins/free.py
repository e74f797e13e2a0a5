"""Free joint (MJCF ``free``/``<freejoint>``, URDF ``floating``): a floating base.

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.free`, and torch
are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid show``,
``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_joint_types(register):
    """Register the free joint type."""
    register(
        LazyClass(
            "kinid_plugins.classes.free:FreeJoint",
            type_name="free",
            description="floating base driven by measured poses (MJCF free, URDF floating)",
            aliases=("floating",),
            mjcf_types=("free",),
            urdf_types=("floating",),
            ndof=6,
            dof_suffixes=(".x", ".y", ".z", ".rx", ".ry", ".rz"),
            angular=False,
            floating=True,
            reads_element=False,
        )
    )
