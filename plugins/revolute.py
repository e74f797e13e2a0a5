"""Revolute joint (URDF ``revolute``/``continuous``, MJCF ``hinge``).

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.revolute`, and
torch are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid
show``, ``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_joint_types(register):
    """Register the revolute joint type."""
    register(
        LazyClass(
            "kinid_plugins.classes.revolute:RevoluteJoint",
            type_name="revolute",
            description=(
                "one rotation about a learnable axis line (URDF revolute/continuous, MJCF hinge)"
            ),
            aliases=("hinge", "continuous"),
            mjcf_types=("hinge",),
            urdf_types=("revolute", "continuous"),
            ndof=1,
            dof_suffixes=("",),
            angular=True,
            floating=False,
            reads_element=False,
        )
    )
