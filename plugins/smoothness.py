"""The ``smooth`` regularizer: joint coordinates that change smoothly in time.

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.smoothness`, and
torch are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid
show``, ``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_regularizers(register):
    """Register the smooth (temporal) regularizer."""
    register(
        LazyClass(
            "kinid_plugins.classes.smoothness:SmoothRegularizer",
            name="smooth",
            description=(
                "AE + weight·Σ‖τ²·q''/scale‖² over windows of consecutive frames (smooth angles)"
            ),
        )
    )
