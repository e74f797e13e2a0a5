"""A pytorch-kinematics ``Chain`` as a learnable :class:`kinid.KinematicModel`.

The semantics and the way back are described in :mod:`kinid.model.pk_interop`.
"""

from __future__ import annotations

import numpy as np

from kinid.errors import ModelStructureError
from kinid.geometry import matrix_pos_quat
from kinid.model.kinematic_model import KinematicModel
from kinid.model.spec import FrameSpec, JointSpec, ModelSpec

__all__ = ["from_pk_chain"]

_PK_TYPES = {"revolute": "revolute", "prismatic": "prismatic"}


def _matrix(transform) -> np.ndarray:
    if transform is None:
        return np.eye(4)
    return transform.get_matrix()[0].detach().cpu().double().numpy()


def from_pk_chain(chain, name: str = "pk_chain"):
    """A learnable :class:`kinid.KinematicModel` with the frames, joints and FK of a pk chain.

    Args:
        chain: A ``pytorch_kinematics.Chain`` (from ``pk.build_chain_from_urdf`` /
            ``_mjcf`` / ``_sdf``, or built by hand).
        name: The model's name.

    Returns:
        A float64 model: every pk frame a ``link`` frame, every movable pk joint a revolute or
        prismatic joint with pk's limits.

    Raises:
        ModelStructureError: Two pk frames or two pk joints share a name, or a joint type kinid
            does not know.
    """
    frames: list[FrameSpec] = []
    seen: set[str] = set()
    stack = [(chain._root, None)]
    while stack:
        frame, parent = stack.pop()
        fname = frame.name.strip("\n")
        if fname in seen:
            raise ModelStructureError(f"pk chain: two frames are named {fname!r}")
        seen.add(fname)
        fixed = _matrix(frame.link.offset) @ _matrix(frame.joint.offset)
        pos, quat = matrix_pos_quat(fixed)
        joints = []
        kind = frame.joint.joint_type
        if kind != "fixed":
            if kind not in _PK_TYPES:
                raise ModelStructureError(
                    f"pk chain: frame {fname!r} has a {kind} joint; expected revolute, "
                    "prismatic or fixed"
                )
            limits = frame.joint.limits
            joint_range = None
            if limits is not None and all(np.isfinite(limits)) and limits[0] < limits[1]:
                joint_range = (float(limits[0]), float(limits[1]))
            axis = frame.joint.axis.detach().cpu().double().numpy()
            kind = _PK_TYPES[kind]
            joints.append(JointSpec(frame.joint.name, kind, axis=axis, range=joint_range))
        frames.append(FrameSpec(fname, parent, pos=pos, quat=quat, joints=joints, kind="link"))
        stack.extend((child, fname) for child in reversed(frame.children))
    return KinematicModel(ModelSpec(name=name, frames=frames))
