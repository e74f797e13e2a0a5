"""The refinement's settings and what it reports back (:mod:`kinid.identify.refinement.refine`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from torch import Tensor

__all__ = ["RefineOutcome", "RefineSettings"]


@dataclass
class RefineSettings:
    """Settings of the refinement.

    Attributes:
        max_iterations: Most LM iterations.
        tolerance: Stop when an accepted step lowers the cost by less than this fraction.
        huber: Residual norm (in loss units, per pair) above ``huber × median`` gets weight
            ``huber × median / norm``; 0 disables the robust weights.
        reject: Pairs with a residual norm above ``reject × median`` are left out (weight 0)
            as outliers; 0 keeps every pair.
        reweight_iterations: The robust weights are recomputed after each of the first this
            many steps, then kept fixed until convergence.
        chi2_tolerance: Once the robust weights are fixed, stop when an undamped Gauss-Newton
            step would lower the cost by less than this many residual variances (cost / degrees
            of freedom, :func:`kinid.identify.refinement.arrow.newton_decrement`): the estimate is
            then
            within ``sqrt(chi2_tolerance)`` standard errors of the local minimum, however small
            the damped steps that reached it.
        pos_scale: Position residual scale (metres).
        rot_scale: Rotation residual scale (radians).
        chunk_elements: Jacobian entries held at once (frames are processed in chunks of
            about this many entries of their body blocks,
            :func:`kinid.identify.refinement.geometry_jacobian.entries_per_frame`, so memory stays
            bounded; 8 M: 64 MB in float64).
        keep_elements: The normal equations keep every chunk's Jacobians for the geodesic
            acceleration's products when they have at most this many entries in all (60 M:
            480 MB in float64); above it those products are recomputed by automatic
            differentiation.
        geodesic: Add the geodesic acceleration to each step, which follows curved, narrow
            valleys of the cost (weakly determined joints) in far fewer iterations. Once an
            accepted step's acceleration is below :data:`STRAIGHT` of its speed the valley is
            straight there, and the remaining steps go without it (it costs a quarter of an
            iteration).
        anderson: Once the robust weights are fixed, extrapolate the steps by Anderson
            acceleration (:mod:`kinid.identify.refinement.anderson`), kept only where it lowers the
            cost
            further than the plain step.
        per_body: Take the robust weights' median per tracked body instead of over all
            pairs: a calibration's static base fits to the noise from the start while the
            flange is still millimetres off, and one median would reject every flange pair.
        progress: Called with ``(iteration, cost)`` after each accepted step.
    """

    max_iterations: int = 100
    tolerance: float = 1e-10
    huber: float = 3.0
    reject: float = 10.0
    reweight_iterations: int = 10
    chi2_tolerance: float = 1e-2
    pos_scale: float = 1e-3
    rot_scale: float = math.radians(0.25)
    chunk_elements: int = 8_000_000
    keep_elements: int = 60_000_000
    geodesic: bool = True
    anderson: bool = True
    per_body: bool = False
    progress: Callable[[int, float], None] | None = None


@dataclass
class RefineOutcome:
    """What the refinement did.

    Attributes:
        iterations: LM iterations run.
        cost_start: Weighted cost before.
        cost_end: Weighted cost after.
        converged: Whether the convergence test was met.
        downweighted: Share of (frame, body) pairs with a robust weight below 1.
        history: Cost after each iteration.
        covariance: See the attribute docstring.
    """

    iterations: int = 0
    cost_start: float = math.nan
    cost_end: float = math.nan
    converged: bool = False
    downweighted: float = 0.0
    history: list[float] = field(default_factory=list)
    accelerated: int = 0
    """Steps where the Anderson extrapolation was taken instead of the plain step."""
    rescued_frames: int = 0
    """Frames with a rejected pair whose angles were restarted from their neighbours'
    (:func:`kinid.identify.refinement.frame_rescue.rescue_frames`) and then fitted better."""
    weights: Tensor | None = None
    """``(m, n)`` robust weight of each (frame, body) pair at the optimum (0 where missing)."""
    null_space: Tensor | None = None
    """``(p, k)`` directions of the geometry the data leave free (see
    :func:`kinid.identify.refinement.arrow.uncertainty`)."""
    covariance: Tensor | None = None
    """Sandwich covariance of the flattened geometry at the optimum (gauge directions are
    arbitrary; only gauge-free functions of it are meaningful)."""
    frames: object = None
    """``(m,)`` numpy indices of the frames refined (set by the run's refine stage), or None."""
    angles: Tensor | None = None
    """``(m, n_dof)`` refined coordinates of those frames (set by the run's refine stage)."""
    root: Tensor | None = None
    """``(m, 6)`` refined corrections of the root's pose in those frames, where the root is a
    marker segment refined with the angles
    (:func:`kinid.identify.refinement.root_pose.refine_frames`), else None."""
    dof: float = math.nan
    """Residual degrees of freedom (6 per informative pair, less the coordinates and the
    parameters): ``cost_end / dof`` is the residual variance, the unit of a Δχ²."""
