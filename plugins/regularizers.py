"""The built-in regularizers: ``ae`` (none), ``ica`` (decorrelated angles) and ``vae``.

Registered as a :class:`kinid.LazyClass`: the class, in :mod:`kinid_plugins.classes.regularizers`,
and torch are imported when it is first used, not when the plugins load (``kinid plugins``, ``kinid
show``, ``kinid data``); the attributes given here are checked against the class's then.
"""

from __future__ import annotations

import kinid
from kinid import LazyClass


@kinid.hookimpl
def register_regularizers(register):
    """Register ae, ica and vae."""
    register(
        LazyClass(
            "kinid_plugins.classes.regularizers:AERegularizer",
            name="ae",
            description="plain autoencoder (no regularization)",
        )
    )
    register(
        LazyClass(
            "kinid_plugins.classes.regularizers:ICARegularizer",
            name="ica",
            description="AE + Σ_{i≠j} cov(q_i, q_j)² of the encoded angles",
        )
    )
    register(
        LazyClass(
            "kinid_plugins.classes.regularizers:VAERegularizer",
            name="vae",
            description=(
                "VAE: Gaussian NLL with learnable log-std (init log 0.05) + weight·KL to N(0,1)"
            ),
        )
    )
