"""Trackers an export wrote, read back as trackers again.

An identified model's URDF writes each tracker as a link fixed to its body (``<body>__tracker``;
MJCF: a site), so that the calibrated file carries the tracker offsets. Identifying again from
that file must reuse those frames, not add a second tracker beside each: the frame becomes a
tracker again (its offset in the ``tracker_offsets`` group), its offset the start.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from kinid.model.kinematic_model import KinematicModel

__all__ = ["adopt_written_tracker", "written_tracker_name"]


def written_tracker_name(body: str) -> str:
    """The frame name the writers give the tracker of ``body``."""
    return f"{body}__tracker"


def adopt_written_tracker(model: KinematicModel, body: str) -> str | None:
    """Make ``<body>__tracker`` a tracker of ``body`` again when an export wrote it.

    It must be a leaf frame whose parent is ``body`` and whose joints (if any) are fixed.

    Returns:
        The tracker's name, or None when the model has no such frame.
    """
    from kinid.model.kinematic_model import TRACKER

    name = written_tracker_name(body)
    index = model.frame_names.index(name) if name in model.frame_names else None
    if index is None or model.parent(name) != body:
        return None
    if any(model.parent(other) == name for other in model.frame_names):
        return None
    for joint in model.frame_joint_names(name):
        if model.joint(joint).ndof or model.joint(joint).floating:
            return None
    model._frames[index] = dataclasses.replace(model._frames[index], kind=TRACKER)
    return name
