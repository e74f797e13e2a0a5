"""The helper links and joints the URDF writer adds, named once, and folded back when read.

A URDF link has one joint, which turns about a line through its ``<origin>``. The URDF writer
(:mod:`kinid.model.formats.urdf_writer`) therefore writes a frame ``F`` whose joints are
``J1 ... Jn`` as the URDF joints ``J1 ... Jn`` with the massless links ``F__J1 ... F__Jn-1``
between them and, when a transform is left over (a hinge whose pivot ``p`` is off its origin),
the massless link ``F__Jn`` and the fixed joint ``F__tail`` (``<origin xyz="-p"/>``) before the
link ``F``. Read link by link, that is n frames; the next export of a model whose pivots moved
would then add ``F__J1__J1``...: a calibrated file fed back to ``kinid identify`` would grow a link
per round trip. :func:`fold_helpers` therefore folds the pattern back into the one frame ``F`` with
the joints ``J1 ... Jn``, so that exporting it again writes the same links and joints:

- each helper ``H`` is named ``F__J`` after its only joint ``J`` (revolute or prismatic), keeps no
  element (no ``<visual>``, ``<collision>``, ``<inertial>``...) and has exactly one child link;
- the chain ends at the link ``F``, placed by the fixed joint ``F__tail`` (without a mimic or kept
  XML) or by its last joint ``Jn``.

With ``X0 ... Xm`` the fixed transforms along the chain (``X0`` placing the first helper, ``Xm``
placing ``F``) and ``M1 ... Mm`` the helpers' motions, ``X0·M1·X1 ... Mm·Xm`` equals
``(X0·X1 ... Xm) · M1' ... Mm'`` with ``Mk' = Ak⁻¹·Mk·Ak`` and ``Ak = Xk ... Xm``: ``F`` is placed
at ``X0 ... Xm`` and joint ``Jk`` turns about (slides along) the axis ``Rᵀ·a`` through the point
``Rᵀ·(p - t)`` for ``Ak = (R, t)``, the same motion, so the same poses for every q. A file grown by
exports made before this fold (``F__J__J``...) is folded link by link back into ``F``.
"""

from __future__ import annotations

import numpy as np

from kinid.geometry import matrix_pos_quat, pose_matrix
from kinid.model.spec import FrameSpec, JointSpec

__all__ = ["LINE_TYPES", "fold_helpers", "helper_link_name", "tail_joint_name", "fixed_joint_name"]

LINE_TYPES = ("revolute", "prismatic")
"""Joint types a helper link may carry: one URDF joint each, their line moved by a transform."""


def helper_link_name(frame: str, step: str) -> str:
    """The massless link after URDF joint ``step`` of ``frame``'s chain (not the last one)."""
    return f"{frame}__{step}"


def tail_joint_name(frame: str) -> str:
    """The fixed joint that closes ``frame``'s chain when a transform is left over."""
    return f"{frame}__tail"


def fixed_joint_name(frame: str) -> str:
    """The fixed joint that hangs a joint-free ``frame`` off its parent."""
    return f"{frame}__fixed"


def _is_helper(helper: FrameSpec, frame: str, children: dict[str, int]) -> bool:
    """Whether ``helper`` is one of the massless links the writer put above ``frame``."""
    if len(helper.joints) != 1 or children.get(helper.name) != 1:
        return False
    joint = helper.joints[0]
    if joint.type not in LINE_TYPES or helper.name != helper_link_name(frame, joint.name):
        return False
    return not any(helper.attrs.values())  # a link that keeps elements is a link of the user's


def _is_tail(frame: FrameSpec) -> bool:
    """Whether ``frame``'s only joint is the fixed joint closing its chain."""
    joint = frame.joints[0] if len(frame.joints) == 1 else None
    if joint is None or joint.type != "fixed" or joint.name != tail_joint_name(frame.name):
        return False
    return joint.mimic is None and not joint.attrs and not joint.params


def _moved(joint: JointSpec, transform: np.ndarray) -> JointSpec:
    """``joint`` conjugated by ``transform``: its motion seen in the frame before ``transform``."""
    rot, shift = transform[:3, :3], transform[:3, 3]
    return JointSpec(
        name=joint.name,
        type=joint.type,
        axis=rot.T @ joint.axis,
        pos=rot.T @ (joint.pos - shift),
        ref=joint.ref,
        range=joint.range,
        mimic=joint.mimic,
        params=joint.params,
        attrs=joint.attrs,
    )


def _fold(helpers: list[FrameSpec], frame: FrameSpec) -> FrameSpec:
    """``frame`` with the joints of ``helpers`` (top first) above it, placed where they began."""
    poses = [pose_matrix(f.pos, f.quat) for f in (*helpers, frame)]  # X0 ... Xm
    after = np.eye(4)  # Ak = Xk ... Xm
    joints: list[JointSpec] = [] if _is_tail(frame) else [frame.joints[0]]
    for k in range(len(helpers) - 1, -1, -1):
        after = poses[k + 1] @ after
        joints.insert(0, _moved(helpers[k].joints[0], after))
    pos, quat = matrix_pos_quat(poses[0] @ after)
    return FrameSpec(
        name=frame.name,
        parent=helpers[0].parent,
        pos=pos,
        quat=quat,
        joints=joints,
        kind=frame.kind,
        attrs=frame.attrs,
    )


def fold_helpers(frames: list[FrameSpec]) -> list[FrameSpec]:
    """Fold the writer's helper links back into their frames (see the module docstring).

    Args:
        frames: A URDF's frames, parents first, one joint each (the root none).

    Returns:
        The frames, parents first, each folded frame in its first helper's place; the same poses
        for every q.
    """
    children: dict[str, int] = {}
    for frame in frames:
        if frame.parent is not None:
            children[frame.parent] = children.get(frame.parent, 0) + 1
    out: list[FrameSpec | None] = list(frames)
    where = {frame.name: k for k, frame in enumerate(frames)}
    for frame in frames:  # parents first: a frame folded here may be a helper of a later one
        if len(frame.joints) != 1 or not (_is_tail(frame) or frame.joints[0].type in LINE_TYPES):
            continue
        helpers: list[FrameSpec] = []
        above = out[where[frame.parent]] if frame.parent is not None else None
        while above is not None and _is_helper(above, frame.name, children):
            helpers.insert(0, above)
            above = out[where[above.parent]] if above.parent is not None else None
        if not helpers:
            continue
        first = where[helpers[0].name]
        for helper in helpers[1:]:
            out[where[helper.name]] = None
        out[where[frame.name]] = None
        out[first] = _fold(helpers, frame)
        where[frame.name] = first
    return [frame for frame in out if frame is not None]
