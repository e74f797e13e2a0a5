"""``report.json``'s ``joint_readings``: each reading's offset, its std, what it trades with.

With joint readings the refinement identifies ``q = s · r + o`` per read coordinate
(:mod:`kinid.identify.readings`). Not every offset is determined by the data alone: rotating
everything below a joint about its axis, and re-placing the lines below and the trackers to
match, changes the offset and no prediction (the registration trades with the lines the same
way). The run reports the model in the gauge closest to the start model
(:func:`kinid.identify.stages.refine.refine`'s gauge rounds), and every offset in it with its
standard error in that gauge; where an offset moves along a free direction of the fit, the
entry says ``gauge_dependent`` and which parameters it trades with. The joints' lines in the
measured frames at the raw zero (``joints``), and the predictions, are gauge-free.

An offset the data do not determine in any gauge has an infinite std (``null`` in
``report.json``) and says why (``offset_not_determined``): no measured body moves with its joint
(the offset alone is a free direction; the covariance's pseudo-inverse would give it ``± 0``),
or its joint's line is not determined (a joint that never moves: its reading is ``constant``,
and its offset is a fixed turn that the lines below it and the trackers take up). Readings of
mimic followers (left out of the fit, :func:`kinid.identify.chain.read_coordinates`) check the
leader's: ``mimic_checks`` gives the RMS of ``follower - (multiplier · leader + offset)`` over the
frames where both are read, in the follower's unit.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from kinid.identify.gauges.calibration import joint_of_column
from kinid.identify.uncertainty.diagnostics import identifiability
from kinid.identify.uncertainty.standard_errors import UNDETERMINED

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["CONSTANT_READING", "TRADE_SHARE", "mimic_checks", "parameter_labels", "readings_report"]

TRADE_SHARE = 0.1
"""Share of an offset's free part a parameter group must carry to be named as traded with."""
CONSTANT_READING = 1e-6
"""A reading whose values span less than this (rad or m) over the recording is constant."""


def parameter_labels(run: IdentifyRun) -> list[str]:
    """A readable label for every component of the run's flattened geometry θ.

    ``joint <name> axis``/``point``/... for joint parameters, ``tracker <body>`` and
    ``body <name>`` for frame transforms, ``registration``, ``offset <coordinate>`` and
    ``scale <coordinate>``.
    """
    chain, model = run.chain, run.model
    owner: dict[int, str] = {}
    for name, module in model.joints().items():
        for key, param in module.named_parameters():
            owner[id(param)] = f"joint {name} {key.removesuffix('_raw')}"
    trackers = {t: b for b, t in zip(chain.bodies, chain.trackers, strict=True)}
    for frame, transform in zip(model.frame_names, model.frame_transforms, strict=True):
        label = f"tracker {trackers[frame]}" if frame in trackers else f"body {frame}"
        for param in transform.parameters():
            owner[id(param)] = label
    if chain.registration is not None:
        for param in chain.registration.parameters():
            owner[id(param)] = "registration"
    labels: list[str] = []
    for param in run.geometry:
        if chain.readings is not None and param is chain.readings.offset:
            labels.extend(f"offset {n}" for n in chain.readings.names)
        elif chain.readings is not None and param is chain.readings.scale:
            labels.extend(f"scale {n}" for n in chain.readings.names)
        else:
            labels.extend([owner.get(id(param), "other")] * param.numel())
    return labels


def _trades(free: np.ndarray, index: int, labels: list[str]) -> list[str]:
    """The parameter groups that carry the free part of component ``index``, largest first."""
    along = free @ free[index]  # the component's projection onto the free directions
    weights: dict[str, float] = {}
    for label, value in zip(labels, along, strict=True):
        weights[label] = weights.get(label, 0.0) + float(value) ** 2
    weights.pop(labels[index], None)
    total = sum(weights.values()) or 1.0
    ranked = sorted(weights.items(), key=lambda item: -item[1])
    return [label for label, weight in ranked if weight >= TRADE_SHARE * total]


def readings_report(run: IdentifyRun) -> dict | None:
    """The ``joint_readings`` section, or None without readings."""
    chain = run.chain
    if chain.readings is None:
        return None
    readings = chain.readings
    folded = {} if run.gauge is None else run.gauge.readings
    labels = parameter_labels(run)
    outcome = run.refinement
    covariance = free = None
    if outcome is not None and outcome.covariance is not None:
        covariance = outcome.covariance.detach().cpu().double().numpy()
        free = outcome.null_space.detach().cpu().double().numpy()
    read = ~run.dataset.readings.isnan().cpu().numpy()
    entries: dict[str, dict] = {}
    for k, (column, name) in enumerate(zip(readings.columns, readings.names, strict=True)):
        joint = joint_of_column(run.model, column)
        angular = bool(run.model.joint(joint).angular)
        unit, factor = ("deg", math.degrees(1.0)) if angular else ("mm", 1e3)
        entry = dict(folded.get(name, {}))
        entry.pop(f"offset_{unit}", None)
        offset = float(readings.offset.detach()[k])
        if name in folded:  # the value before it was folded into the origin
            offset = folded[name][f"offset_{unit}"] / factor
        entry = {
            f"offset_{unit}": offset * factor,
            "scale": float(readings.scale.detach()[k]),
            "frames_read": float(read[:, column].mean()),
            **entry,
        }
        values = np.asarray(run.recording.joints[name], dtype=np.float64)
        values = values[np.isfinite(values)]
        if values.size and float(np.ptp(values)) < CONSTANT_READING:
            entry["constant"] = True
        joint_free = _joint_not_determined(run, joint)
        for kind, label in (("offset", f"offset {name}"), ("scale", f"scale {name}")):
            if covariance is None or label not in labels:
                continue
            index = labels.index(label)
            std = math.sqrt(max(covariance[index, index], 0.0))
            share = (
                float(np.linalg.norm(free[index])) if free is not None and free.shape[1] else 0.0
            )
            alone = share**2 > 1.0 - UNDETERMINED  # the parameter on its own moves no prediction
            if alone or joint_free:
                std = math.inf
                entry[f"{kind}_not_determined"] = (
                    f"no measured body moves with joint {joint}" if alone else joint_free
                )
            entry[f"{kind}_std" + (f"_{unit}" if kind == "offset" else "")] = std * (
                factor if kind == "offset" else 1.0
            )
            if share > math.sqrt(UNDETERMINED) and not alone:  # alone, it trades with nothing
                entry[f"{kind}_gauge_dependent"] = True
                entry[f"{kind}_trades_with"] = _trades(free, index, labels)
        entries[name] = entry
    return {
        "model": "q = scale * reading + offset (scale 1 unless --reading-scale)",
        "gauge": "of the models that fit equally, the one whose parameters differ least from "
        "the start model; a gauge-dependent offset's value and std are that gauge's",
        "free_directions": 0 if free is None else int(free.shape[1]),
        "parameters": len(labels),
        "base_parameters": len(labels) - (0 if free is None else int(free.shape[1])),
        "coordinates": entries,
        **({"mimic_checks": checks} if (checks := mimic_checks(run)) else {}),
    }


def _joint_not_determined(run: IdentifyRun, joint: str) -> str | None:
    """Why the data do not determine ``joint``'s line (None when they do, or are not known)."""
    std = (run.joint_std or {}).get(joint)
    if std is None or not identifiability(std).startswith("not determined"):
        return None
    return f"the data do not determine joint {joint}'s line"


def mimic_checks(run: IdentifyRun) -> dict[str, dict]:
    """Each read mimic follower against its leader's reading: ``report.json``'s ``mimic_checks``.

    The follower is no coordinate of the model (its reading is left out of the fit); where the
    leader is read too, the follower's reading should be ``multiplier · leader + offset``. Per
    follower: ``leader``, ``multiplier``, ``offset``, the ``frames`` where both are read and the
    RMS of the difference there (``rms_deg`` or ``rms_mm``, the follower's unit; None without
    such frames).
    """
    model, joints = run.model, run.recording.joints
    out: dict[str, dict] = {}
    for name in run.chain.readings_left_out:
        mimic = model.mimic_of(name) if name in model.joints() else None
        if mimic is None:
            continue
        leader, gain, offset = mimic
        coordinate = model.joint_names[model.joint_columns(leader)[0]]
        unit, factor = ("deg", math.degrees(1.0)) if model.joint(name).angular else ("mm", 1e3)
        follower = np.asarray(joints[name], dtype=np.float64)
        lead = np.asarray(joints.get(coordinate, np.full_like(follower, np.nan)), np.float64)
        both = np.isfinite(follower) & np.isfinite(lead)
        gap = follower[both] - (gain * lead[both] + offset)
        out[name] = {
            "leader": coordinate,
            "multiplier": gain,
            "offset": offset,
            "frames": int(both.sum()),
            f"rms_{unit}": float(factor * np.sqrt(np.mean(gap**2))) if gap.size else None,
        }
    return out
