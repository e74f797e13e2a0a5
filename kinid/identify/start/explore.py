"""The local optima of tracked pairs with several hinges: restarts, the lowest cost, ambiguity.

The functional start (:mod:`kinid.identify.start.functional_start`) puts the data's functional axis
on
one hinge line of each tracked pair: the one closest to it in the model file. With several
hinges between two tracked bodies (a knee's flexion, varus and rotation; a thumb's CMC and MCP)
that choice, and the sense it gives the axis, pick the basin the refinement ends in: a file
whose hinges are mislabelled or far off lands the refinement on a wrong chain that fits almost
as well. :func:`explore` restarts from the other choices — every hinge line of the pair on the
functional axis, in either sense — and keeps the lowest refinement cost:

1. each start is the run's optimum with that pair placed afresh
   (:func:`kinid.identify.start.restarts.restart`: its hinges and the trackers below set back to the
   model file's, placed by the functional start with that choice), its frames' angles from the
   placed hinge's functional angle and IK;
2. it is screened: dropped when its cost before any step is over :data:`START_FACTOR` times the
   run's own, else refined on :data:`SCREEN_FRAMES` evenly spaced frames for at most
   :data:`SCREEN_ITERATIONS` steps. A start whose cost there is over :data:`SCREEN_MARGIN`
   residual variances above the run's own optimum's on those frames is dropped, and so is one that
   lands on the same optimum (cost within :data:`SAME_CHI2` and gauge-free joints within their
   standard errors);
3. the others (at most :data:`MAX_REFINED`, the lowest screened costs) are refined on every
   frame, as the refine stage does. Costs are compared with each pair's residual capped
   (:data:`REJECT_CAP` medians): a robust cost would reward an optimum for leaving out what it
   cannot fit;
4. the lowest cost is kept (the run's own optimum stays when the lowest is the same optimum
   within :data:`SAME_CHI2`, reached to another precision). Another optimum within
   :data:`AMBIGUOUS_CHI2` (Δχ², in residual variances) is as plausible: the joints on which the
   two disagree by more than their standard error are reported poorly determined, with that
   cause, and their standard errors grow to cover the difference.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.identify.learning.dataset import evenly_spaced
from kinid.identify.metrics import pose_residual
from kinid.identify.refinement.refine import RefineOutcome, RefineSettings, refine
from kinid.identify.stages.base import world_from_model
from kinid.identify.stages.refine import frame_unknowns, refine_settings, refined_joint_std
from kinid.identify.start.restarts import angles_by_ik, restart, starts
from kinid.identify.uncertainty.joint_geometry import joint_geometry
from kinid.tools.evaluate import compare_joints

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = [
    "AMBIGUOUS_CHI2",
    "SAME_CHI2",
    "SCREEN_FRAMES",
    "SCREEN_ITERATIONS",
    "SCREEN_MARGIN",
    "explore",
]

SCREEN_FRAMES = 300
"""Frames (evenly spaced over the refined ones) a start is screened on."""
SCREEN_ITERATIONS = 8
"""Most refinement steps of the screening."""
SCREEN_MARGIN = 40.0
"""A start goes on to the full refinement when its screened cost is below the default's plus
this many residual variances."""
START_FACTOR = 5.0
"""A start whose cost before any step is over this many times the run's own optimum's on the
screened frames is dropped without screening (the few steps would not bring it back)."""
MAX_REFINED = 2
"""Most starts refined on every frame (the lowest screened costs): each costs a refinement."""
SAME_CHI2 = 1.0
"""Optima whose costs differ by less than this many residual variances, and whose joints agree
within their standard errors, are the same optimum (reached to a different precision)."""
AMBIGUOUS_CHI2 = 4.0
"""Another optimum whose cost is within this many residual variances of the lowest is as
plausible (two standard errors of one parameter)."""
REJECT_CAP = 10.0
"""The optima's costs are compared with every pair's residual norm capped at this many times
the median of the run's own optimum (the refinement leaves pairs above it out)."""
DEFAULT_LABEL = "the run's own start"
"""The exploration's name for the start the run refined first."""


@dataclass
class _Optimum:
    label: str
    state: dict
    outcome: RefineOutcome
    cost: float
    """The comparable cost on every refined frame (:func:`_comparable_cost`)."""


def _state(chain) -> dict:
    return {k: v.detach().clone() for k, v in chain.state_dict().items()}


def _settings(run: IdentifyRun, **changes) -> RefineSettings:
    return replace(refine_settings(run), progress=None, **changes)


def _squared_norms(run: IdentifyRun, unknowns, batch, chain=None) -> torch.Tensor:
    """``(m, n)`` squared scaled residual norm of each (frame, body) pair at ``unknowns``.

    ``chain`` is the module the refinement solves and ``unknowns`` its frames' unknowns
    (:class:`kinid.identify.refinement.root_pose.FrameUnknowns`); None: the run's chain, whose
    unknowns are the angles.
    """
    train = run.config.train
    chain = run.chain if chain is None else chain
    with torch.no_grad():
        pred = chain(unknowns.to(batch.world), batch.anchor, batch.readings)
        r = pose_residual(pred, batch.world, batch.mask, train.pos_scale, train.rot_scale)
    return r.square().sum(-1)


def _comparable_cost(run: IdentifyRun, angles, batch, cap: float, chain=None) -> float:
    """The chain's fit to ``batch`` at ``angles``: squared residual norms capped at ``cap²``.

    Robust costs are not comparable between optima (a wrong one can leave out what it cannot
    fit); capped at the same value for all, leaving a pair out is no cheaper than fitting it
    badly.
    """
    return float(_squared_norms(run, angles, batch, chain).clamp(max=cap * cap).sum())


def _cap(squared: torch.Tensor, mask: torch.Tensor) -> float:
    """:data:`REJECT_CAP` times the median residual norm of the informative pairs.

    An anchor's pairs, which the fit reproduces exactly, are left out.
    """
    norms = squared.sqrt()
    informative = mask & (norms > 1e-6)
    if not bool(informative.any()):
        return 1.0
    return REJECT_CAP * float(norms[informative].median())


def _differences(a: dict, b: dict, std: dict) -> dict[str, dict]:
    """Gauge-free joint entries on which two optima disagree by more than their std.

    Args:
        a: One optimum's joint geometry
        (:func:`kinid.identify.uncertainty.joint_geometry.joint_geometry`).
        b: The other's.
        std: The standard errors (the kept optimum's).

    Returns:
        ``joint → {side: {"axis_deg", "line_mm"}}``.
    """
    out: dict[str, dict] = {}
    for joint, sides in compare_joints({"joints": a}, {"joints": b}).items():
        for side, entry in sides.items():
            if entry is None:
                continue
            spread = std.get(joint) or {}
            axis_std = spread.get(f"axis_in_{side}_deg", math.inf)
            line_std = spread.get(f"point_in_{side}_mm", math.inf)
            axis, line = entry["axis_deg"] or 0.0, entry["line_mm"] or 0.0
            if axis > axis_std or line > line_std:
                out.setdefault(joint, {})[side] = {"axis_deg": axis, "line_mm": line}
    return out


def _widen(std: dict, differences: dict[str, dict]) -> None:
    """Grow each disagreeing entry's std to ``√(std² + difference²)`` (first lines and lists)."""
    for joint, sides in differences.items():
        entry = std.get(joint)
        if entry is None:
            continue
        for side, diff in sides.items():
            for key, extra in (
                (f"axis_in_{side}_deg", "axis_deg"),
                (f"point_in_{side}_mm", "line_mm"),
            ):
                if entry.get(key) is not None and math.isfinite(entry[key]):
                    entry[key] = math.hypot(entry[key], diff[extra])
            for many, extra in (
                (f"axes_in_{side}_deg", "axis_deg"),
                (f"points_in_{side}_mm", "line_mm"),
            ):
                values = entry.get(many)
                if values and values[0] is not None and math.isfinite(values[0]):
                    values[0] = math.hypot(values[0], diff[extra])


def explore(run: IdentifyRun) -> dict | None:
    """Restart the refinement from the other functional starts; keep the lowest cost.

    Updates ``run`` in place when another start wins (the chain's geometry, ``refinement``,
    ``joint_std``) and widens ``joint_std`` where another optimum is as plausible.

    Returns:
        ``report.json``'s ``exploration`` (see :mod:`kinid.identify.start.explore`), or None when
        the
        run has no tracked pair with several hinges (or no refinement).
    """
    candidates = starts(run.initial_guess)
    main = run.refinement
    if not candidates or main is None or run.start_state is None or main.angles is None:
        return None
    began = time.perf_counter()
    chain, device = run.chain, run.model.device
    # what the refinement solves: with a marker root, its pose per frame too
    unknowns = frame_unknowns(run)
    solved, own_unknowns = unknowns.chain, unknowns.unknowns(main.angles, main.root)
    frames = np.asarray(main.frames)
    kept = _state(chain)
    batch = unknowns.batch(run.dataset.batch(frames, device))
    own_squared = _squared_norms(run, own_unknowns, batch, solved)
    cap = _cap(own_squared, batch.mask)
    screen = evenly_spaced(frames, SCREEN_FRAMES)
    rows = torch.as_tensor(np.searchsorted(frames, screen))
    screen_batch = unknowns.batch(run.dataset.batch(screen, device))
    screening = _settings(run, max_iterations=SCREEN_ITERATIONS)
    own_cost = _comparable_cost(run, own_unknowns[rows], screen_batch, cap, solved)
    own_geometry = _geometry(run)
    screen_variance = main.cost_end / main.dof
    std = copy.deepcopy(run.joint_std or {})
    tried = [{"start": DEFAULT_LABEL, "screened_cost": own_cost}]
    promising = []
    for start in candidates:
        placed = restart(run, kept, start)
        q = angles_by_ik(run, placed, own_unknowns[rows], screen, screen_batch, solved)
        at_start = _comparable_cost(run, q, screen_batch, cap, solved)
        if at_start > START_FACTOR * own_cost:  # too far for the screening's few steps
            tried.append({"start": start.label, "start_cost": at_start, "outcome": "worse"})
            continue
        q, screened = refine(solved, run.geometry, screen_batch, q, screening)
        cost = _comparable_cost(run, q, screen_batch, cap, solved)
        delta = (cost - own_cost) / screen_variance
        here = _geometry(run)
        seen = [(own_cost, own_geometry)] + [(c, g) for *_, c, g in promising]
        same = any(
            abs(cost - c) / screen_variance < SAME_CHI2 and not _differences(here, g, std)
            for c, g in seen
        )
        verdict = "worse" if delta > SCREEN_MARGIN else "same optimum" if same else "refined"
        tried.append(
            {
                "start": start.label,
                "start_cost": at_start,
                "screened_cost": cost,
                "outcome": verdict,
            }
        )
        if verdict == "refined":
            promising.append((start, placed, _state(chain), cost, here))
    promising.sort(key=lambda item: item[3])
    for start, *_ in promising[MAX_REFINED:]:  # two with lower screened costs go on
        for entry in tried:
            if entry["start"] == start.label:
                entry["outcome"] = "not refined (others screened lower)"
    promising = promising[:MAX_REFINED]
    optima = [_Optimum(DEFAULT_LABEL, kept, main, float(own_squared.clamp(max=cap * cap).sum()))]
    for start, placed, state, *_ in promising:
        chain.load_state_dict(state)
        q = angles_by_ik(run, placed, own_unknowns, frames, batch, solved)
        refined, outcome = refine(solved, run.geometry, batch, q, _settings(run))
        cost = _comparable_cost(run, refined, batch, cap, solved)
        outcome.frames, outcome.angles = frames, unknowns.finish(refined, outcome)
        optima.append(_Optimum(start.label, _state(chain), outcome, cost))
    geometry = {optimum.label: _geometry_at(run, optimum.state) for optimum in optima}
    best, own = min(optima, key=lambda o: o.cost), optima[0]
    own_variance = own.outcome.cost_end / own.outcome.dof
    if (best.cost - own.cost) / own_variance > -SAME_CHI2 and not _differences(
        geometry[best.label], geometry[own.label], std
    ):
        best = own  # the same optimum reached to another precision: the run's own stays
    chain.load_state_dict(best.state)
    if best is not own:
        run.refinement = best.outcome
        run.joint_std = refined_joint_std(run, best.outcome)
        std = copy.deepcopy(run.joint_std)
    variance = best.outcome.cost_end / best.outcome.dof
    entries, ambiguous = [], {}
    for optimum in optima:
        delta = (optimum.cost - best.cost) / variance
        differences = _differences(geometry[optimum.label], geometry[best.label], std)
        same = optimum is best or (delta < SAME_CHI2 and not differences)
        if not same and delta < AMBIGUOUS_CHI2:
            for joint in differences:
                ambiguous[joint] = (
                    f"another optimum ({optimum.label}) fits within the noise "
                    f"(Δχ² {delta:.2g}) with it elsewhere"
                )
            _widen(run.joint_std or {}, differences)
        entries.append(
            {
                "start": optimum.label,
                "cost": optimum.cost,
                "delta_chi2": delta,
                "kept": optimum is best,
                "same_as_kept": same,
                "disagreement": differences,
            }
        )
    return {
        "starts": 1 + len(candidates),
        "screened": tried,
        "refined": len(optima),
        "distinct_optima": sum(not e["same_as_kept"] for e in entries) + 1,
        "kept": best.label,
        "residual_variance": variance,
        "cost": "squared scaled residual norms of the refined frames, each capped at "
        f"{cap:.3g}² ({REJECT_CAP:g}× the median norm of the run's own optimum)",
        "optima": entries,
        "ambiguous_joints": ambiguous,
        "seconds": time.perf_counter() - began,
    }


def _geometry_at(run: IdentifyRun, state: dict) -> dict:
    """The joint geometry of the chain in ``state`` (the chain is left in it)."""
    run.chain.load_state_dict(state)
    return _geometry(run)


def _geometry(run: IdentifyRun) -> dict:
    tracked = dict(zip(run.chain.bodies, run.chain.trackers, strict=True))
    return joint_geometry(run.model, tracked, world_from_model(run.chain))
