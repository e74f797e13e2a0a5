"""Prismatic joint (URDF ``prismatic``, MJCF ``slide``): ``T(q) = Trans(a · (q - ref))``.

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.prismatic`, and
torch are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid
show``, ``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_joint_types(register):
    """Register the prismatic joint type."""
    register(
        LazyClass(
            "kinid_plugins.classes.prismatic:PrismaticJoint",
            type_name="prismatic",
            description="one translation along a learnable axis (URDF prismatic, MJCF slide)",
            aliases=("slide",),
            mjcf_types=("slide",),
            urdf_types=("prismatic",),
            ndof=1,
            dof_suffixes=("",),
            angular=False,
            floating=False,
            reads_element=False,
        )
    )
