"""The ``mlp`` encoder: multilayer perceptrons from measured poses to joint coordinates.

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.mlp`, and torch
are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid show``,
``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_encoders(register):
    """Register the MLP encoder."""
    register(
        LazyClass(
            "kinid_plugins.classes.mlp:MLPEncoder",
            name="mlp",
            description="MLP neural IK (the reference's 256-256-128-64 LeakyReLU network)",
        )
    )
