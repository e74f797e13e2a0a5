"""Fixed joint (URDF ``fixed``): no motion; it keeps the joint's name across a URDF round trip.

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.fixed`, and
torch are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid
show``, ``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_joint_types(register):
    """Register the fixed joint type."""
    register(
        LazyClass(
            "kinid_plugins.classes.fixed:FixedJoint",
            type_name="fixed",
            description="no motion: a rigid connection (URDF fixed)",
            aliases=("weld",),
            mjcf_types=(),
            urdf_types=("fixed",),
            ndof=0,
            dof_suffixes=(),
            angular=False,
            floating=False,
            reads_element=False,
        )
    )
