"""Restarts of a refined chain: a tracked pair's hinges placed afresh by the functional start.

:func:`starts` lists, for every tracked pair with several hinge lines, the functional starts
the run did not take (each hinge line on the data's functional axis, in either sense);
:func:`restart` puts one on the chain: the pair's hinges and the trackers of its child and the
bodies below are set back to the model file's and placed by
:func:`~kinid.identify.start.functional_start.functional_start` with that choice, while the rest of
the
chain keeps the optimum it had; :func:`angles_by_ik` gives the frames' angles for it.
:mod:`kinid.identify.start.explore` refines and compares them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.identify.refinement.ik import solve_ik
from kinid.identify.start.functional_start import functional_start
from kinid.identify.start.tracked import Tracked, tracked_units, unit_parents

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["IK_ITERATIONS", "Start", "angles_by_ik", "restart", "starts"]

IK_ITERATIONS = 10
"""Per-frame IK steps that give a start its frames' angles."""


@dataclass(frozen=True)
class Start:
    """One restart: a tracked pair's hinge line on the functional axis, in one sense."""

    child: str
    """The pair's tracked child body (or marker segment)."""
    line: int
    """Index into the pair's hinge lines (``initial_guess["pairs"][child]["hinges"]``)."""
    sense: float
    """+1: the data's axis as found; -1: reversed."""
    label: str
    """What the start is, for the report."""


def starts(initial_guess: dict) -> list[Start]:
    """Every start other than the default, for each tracked pair with several hinge lines."""
    out = []
    for child, pair in (initial_guess.get("pairs") or {}).items():
        hinges = pair.get("hinges") or []
        if len(hinges) < 2:
            continue
        default = pair.get("line")
        for line, name in enumerate(hinges):
            for sense in (1.0, -1.0):
                if line == default and sense > 0:
                    continue
                reversed_ = ", reversed" if sense < 0 else ""
                label = f"{child}: {name} on the functional axis{reversed_}"
                out.append(Start(child, line, sense, label))
    return out


def _start_angles(run: IdentifyRun, placed: dict, base: torch.Tensor, frames) -> torch.Tensor:
    """Each frame's start: the kept optimum's angles (``base``) and the fresh pairs' ones.

    The pairs placed afresh start at their reference angles, their placed hinges at the
    functional angles.
    """
    model = run.model
    q = base.detach().clone()
    columns = placed["columns"]
    if columns:
        q[:, columns] = model.qpos0().detach().to(q)[columns]
    for pair in placed["pairs"].values():
        if "reference_angle_deg" in pair:
            column = model.joint_columns(pair["joint"])[pair.get("dof", 0)]
            q[:, column] = math.radians(pair["reference_angle_deg"])
    for column, (known, values) in placed["angles"].items():
        lookup = np.full(run.recording.n_frames, np.nan)
        lookup[known] = values
        found = lookup[frames]
        hit = np.isfinite(found)
        q[torch.as_tensor(hit), column] = torch.as_tensor(found[hit], dtype=q.dtype)
    return q


def _below(run: IdentifyRun, child: str) -> dict[str, Tracked]:
    """``child`` and every tracked unit below it (:func:`tracked_units`), by name."""
    units = tracked_units(run)
    parents = unit_parents(run, units)
    out = {next(i for i, unit in enumerate(units) if unit.name == child)}
    grew = True
    while grew:
        more = {i for i, p in enumerate(parents) if p in out} - out
        out |= more
        grew = bool(more)
    return {units[i].name: units[i] for i in out}


def _reset(run: IdentifyRun, units: dict[str, Tracked]) -> list[str]:
    """Set the joints above each of ``units`` and its trackers back to the model file's.

    The joints are those up to the unit's tracked parent; returns their names.
    """
    chain, model = run.chain, run.model
    names = {id(p): n for n, p in chain.named_parameters()}
    tracked = {*chain.bodies, *(unit.name for unit in tracked_units(run))}
    modules, joints = [], []
    for body, unit in units.items():
        modules.extend(model.frame_transforms[model.frame_names.index(t)] for t in unit.trackers)
        frame = body
        while frame is not None and (frame == body or frame not in tracked):
            joints.extend(model.frame_joint_names(frame))
            frame = model.parent(frame)
    modules.extend(model.joint(j) for j in joints)
    with torch.no_grad():
        for module in modules:
            for param in module.parameters():
                param.copy_(run.start_state[names[id(param)]])
    return joints


def restart(run: IdentifyRun, kept: dict, start: Start) -> dict:
    """The kept optimum, with ``start``'s pair (and the pairs below it) placed afresh.

    The pair's hinges and the trackers of its child and the bodies below are set back to the
    model file's, and the functional start places them with ``start``'s choice; the rest of
    the chain keeps the kept optimum's geometry.

    Returns:
        ``{"pairs", "angles", "columns"}``: the functional start's pairs, the placed hinges'
        per-frame angles (:func:`~kinid.identify.start.functional_start.functional_start`), and the
        columns of q placed afresh.
    """
    run.chain.load_state_dict(kept)
    below = _below(run, start.child)
    joints = _reset(run, below)
    angles: dict = {}
    choice = {start.child: (start.line, start.sense)}
    guess = functional_start(run, choice, angles, only=set(below))
    columns = [c for j in joints for c in run.model.joint_columns(j)]
    return {"pairs": guess.get("pairs", {}), "angles": angles, "columns": columns}


def angles_by_ik(run: IdentifyRun, placed: dict, base, frames, batch, chain=None) -> torch.Tensor:
    """The frames' angles at the chain's geometry by IK, from :func:`_start_angles`.

    ``chain``: the module the refinement solves (the run's chain when None); ``base`` and the
    result are its frames' unknowns (:class:`kinid.identify.refinement.root_pose.FrameUnknowns`:
    the angles first).
    """
    q0 = _start_angles(run, placed, base, frames).to(batch.world)
    train = run.config.train
    return solve_ik(
        run.chain if chain is None else chain,
        batch,
        q0,
        IK_ITERATIONS,
        pos_scale=train.pos_scale,
        rot_scale=train.rot_scale,
    )
