"""Standard errors of the reported joint geometry from a covariance of the parameters.

The reported axes and points (:func:`kinid.identify.uncertainty.joint_geometry.joint_geometry`) are
functions of
the geometry parameters θ; their Jacobian is taken by forward differences and the covariance of θ
(from :func:`kinid.identify.refinement.refine.refine`) propagated through it. The axis error is the
RMS angle
of the unit axis (degrees), the point error the RMS displacement of the line perpendicular to the
axis (mm).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from kinid.identify.uncertainty.joint_geometry import joint_geometry

__all__ = ["joint_std"]


def _flatten(joints: dict) -> tuple[np.ndarray, list[tuple[str, str, str, int]]]:
    """Every reported axis and point as one vector; keys ``(joint, side, kind, line)``.

    The first line of each joint comes first (``axis_in_<side>``/``point_in_<side>``), in the
    order they always had; the further lines of multi-DOF joints (``axes_in_<side>[k]``) follow.
    """
    values, keys = [], []
    for name, entry in joints.items():
        for side in ("parent", "child"):
            for kind in ("axis", "point"):
                value = entry.get(f"{kind}_in_{side}")
                if value is not None:
                    values.extend(value)
                    keys.append((name, side, kind, 0))
    for name, entry in joints.items():
        for side in ("parent", "child"):
            for kind, many in (("axis", "axes"), ("point", "points")):
                for k, value in enumerate(entry.get(f"{many}_in_{side}") or []):
                    if k > 0 and value is not None:
                        values.extend(value)
                        keys.append((name, side, kind, k))
    return np.asarray(values, dtype=np.float64), keys


UNDETERMINED = 1e-4
"""Share of a quantity's sensitivity along the free directions above which it is undetermined
(a gauge-free quantity has none, up to the finite-difference error)."""


def _moves_along(rows: np.ndarray, free: np.ndarray) -> bool:
    along = np.linalg.norm(rows @ free)
    return bool(along > UNDETERMINED * max(np.linalg.norm(rows), 1e-12))


def joint_std(
    model,
    params: list[torch.nn.Parameter],
    covariance: torch.Tensor,
    tracked: dict[str, str],
    world_from_model: np.ndarray | Callable[[], np.ndarray | None] | None = None,
    step: float = 1e-7,
    null_space: torch.Tensor | None = None,
    reference: Callable[[], torch.Tensor] | None = None,
) -> dict[str, dict]:
    """Standard errors of every joint's reported axis and point.

    Returns, per joint, ``{"axis_in_parent_deg", "point_in_parent_mm", "axis_in_child_deg",
    "point_in_child_mm"}`` (its first line) for the sides that exist, and the same for every
    line as lists: ``axes_in_parent_deg``, ``points_in_parent_mm``, ... (one entry per line).

    Args:
        model: The model at the optimum.
        params: The parameters the covariance is over, in its order (restored afterwards).
        covariance: ``(p, p)`` covariance of the flattened ``params``.
        tracked: As for :func:`kinid.identify.uncertainty.joint_geometry.joint_geometry`.
        world_from_model: As for :func:`kinid.identify.uncertainty.joint_geometry.joint_geometry`,
        or a
            function giving it from the current parameters (a learned registration is among
            ``params``: the joints in the data's world move with it).
        step: Forward-difference step on each parameter.
        null_space: ``(p, k)`` directions the data leave free. A reported quantity that moves
            along one of them is not determined by the data: its std is ``inf`` (the
            covariance's pseudo-inverse would give it zero). Gauge directions move none.
        reference: Gives the coordinates the lines are expressed at
            (:func:`kinid.identify.uncertainty.joint_geometry.joint_geometry`'s ``q``) from the
            current
            parameters: with joint readings the raw zero moves with the offsets.
    """

    def geometry() -> dict:
        registration = world_from_model() if callable(world_from_model) else world_from_model
        return joint_geometry(
            model, tracked, registration, None if reference is None else reference()
        )

    flat = torch.cat([p.detach().reshape(-1) for p in params])
    sizes = [p.numel() for p in params]
    reported = geometry()
    base, keys = _flatten(reported)
    jacobian = np.zeros((base.size, flat.numel()))

    def assign(vector: torch.Tensor) -> None:
        with torch.no_grad():
            for param, value in zip(params, vector.split(sizes), strict=True):
                param.copy_(value.reshape(param.shape))

    try:
        for i in range(flat.numel()):  # forward differences: ~1e-7 relative, plenty for a std
            moved = flat.clone()
            moved[i] += step
            assign(moved)
            ahead = _flatten(geometry())[0]
            jacobian[:, i] = (ahead - base) / step
    finally:
        assign(flat)
    cov = jacobian @ covariance.detach().cpu().double().numpy() @ jacobian.T
    free = None if null_space is None else null_space.detach().cpu().double().numpy()
    values: dict[tuple[str, str, str, int], float | None] = {}
    for index, (name, side, kind, k) in enumerate(keys):
        block = cov[3 * index : 3 * index + 3, 3 * index : 3 * index + 3]
        rows = jacobian[3 * index : 3 * index + 3]
        axis_key = (name, side, "axis", k)
        perp = None  # projector perpendicular to the point's axis: sliding along it is free
        if kind == "point" and axis_key in keys:
            axis_index = keys.index(axis_key)
            axis = base[3 * axis_index : 3 * axis_index + 3]
            perp = np.eye(3) - np.outer(axis, axis)
            rows = perp @ rows
        if kind == "axis" and (reported[name].get("direction_gauges") or [False] * (k + 1))[k]:
            values[(name, side, kind, k)] = None  # a gauge: the data do not choose it
        elif free is not None and free.shape[1] and _moves_along(rows, free):
            values[(name, side, kind, k)] = math.inf
        elif kind == "axis":
            values[(name, side, kind, k)] = math.degrees(math.sqrt(max(np.trace(block), 0.0)))
        else:
            if perp is not None:
                block = perp @ block @ perp
            values[(name, side, kind, k)] = 1e3 * math.sqrt(max(np.trace(block), 0.0))
    out: dict[str, dict] = {}
    for (name, side, kind, k), value in values.items():  # first lines first, in key order
        suffix = "deg" if kind == "axis" else "mm"
        entry = out.setdefault(name, {})
        if k == 0:
            entry[f"{kind}_in_{side}_{suffix}"] = value
        plural = "axes" if kind == "axis" else "points"
        listed = entry.setdefault(f"{plural}_in_{side}_{suffix}", [])
        listed.extend([None] * (k - len(listed)))  # a line without one (a gauge point) is None
        listed.append(value)
    for name, entry in out.items():  # None up to the joint's number of lines
        for key, listed in entry.items():
            if isinstance(listed, list):
                plural, side = key.split("_in_")[0], key.split("_in_")[1].rsplit("_", 1)[0]
                count = len(reported[name].get(f"{plural}_in_{side}") or ())
                listed.extend([None] * (count - len(listed)))
    return out
