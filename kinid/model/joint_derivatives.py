"""Closed-form derivatives a joint type may give of its linear terms (an optional fast path).

The refinement needs, per joint, the derivatives of its motion by its parameters and its
coordinates. Without help they come from forward-mode AD on the joint alone
(:func:`kinid.identify.refinement.local_jacobians.joint_jacobian`); a type whose
:meth:`~kinid.JointType.linear_terms` has simple derivatives gives them in closed form through
:meth:`~kinid.JointType.linear_terms_derivatives`, which is faster and keeps torch's
forward-mode machinery (and its start-up cost) out of a run.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

__all__ = ["LinearTermsDerivatives"]


@dataclass(frozen=True, eq=False)
class LinearTermsDerivatives:
    """:meth:`~kinid.JointType.linear_terms` and their derivatives.

    The coefficients depend on the coordinates only, the basis and base on the parameters only
    (a type whose coefficients depend on a parameter does not use this path).
    """

    coeffs: Tensor
    """``(m, k)`` per-frame coefficients, as ``linear_terms`` gives them."""
    basis: Tensor
    """``(k, 3, 4)``."""
    base: Tensor
    """``(3, 4)``."""
    coeffs_by_q: Tensor
    """``(m, k, ndof)``: derivative of each frame's coefficients by its coordinates."""
    by_parameter: dict[str, tuple[Tensor, Tensor]]
    """Per parameter name (as ``named_parameters`` gives it): the derivatives of ``basis`` and
    ``base`` by its entries flattened, ``(numel, k, 3, 4)`` and ``(numel, 3, 4)``. Every
    parameter the motion depends on must be listed."""
