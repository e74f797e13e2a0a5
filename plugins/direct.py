"""The ``direct`` encoder: per-frame joint coordinates optimised directly (no network).

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.direct`, and
torch are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid
show``, ``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_encoders(register):
    """Register the direct (per-frame) encoder."""
    register(
        LazyClass(
            "kinid_plugins.classes.direct:DirectEncoder",
            name="direct",
            description="per-frame joint coordinates optimised directly; IK for other frames",
        )
    )
