"""Ball joint (MJCF ``ball``): three rotational DOF about a learnable centre ``p``.

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.ball`, and torch
are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid show``,
``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_joint_types(register):
    """Register the ball joint type."""
    register(
        LazyClass(
            "kinid_plugins.classes.ball:BallJoint",
            type_name="ball",
            description="spherical joint: any rotation about a learnable centre (MJCF ball)",
            aliases=("spherical",),
            mjcf_types=("ball",),
            urdf_types=(),
            ndof=3,
            dof_suffixes=(".rx", ".ry", ".rz"),
            angular=True,
            floating=False,
            reads_element=False,
        )
    )
