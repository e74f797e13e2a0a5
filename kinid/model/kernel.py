"""The batched forward-kinematics kernel behind :meth:`kinid.KinematicModel.forward`.

Poses are affine ``(..., 3, 4)`` matrices ``[R | t]``; a pose without a batch dimension is a
constant of the batch (a fixed chain from the world). Constants are folded together before they
meet the batch, and a joint whose motion is linear in a few per-frame coefficients
(:meth:`kinid.JointType.linear_terms`: revolute, prismatic) has the fixed transform before it folded
into its basis, so a body below a moving parent costs one ``addmm`` and one ``baddbmm``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from kinid.geometry import quat_to_matrix

__all__ = ["compose", "affine", "homogeneous", "invert", "run"]


def affine(rot: Tensor, trans: Tensor) -> Tensor:
    """``[R | t]`` of shape ``(..., 3, 4)``."""
    return torch.cat([rot, trans.unsqueeze(-1)], dim=-1)


def homogeneous(pose: Tensor) -> Tensor:
    """``(..., 4, 4)`` matrices of affine ``(..., 3, 4)`` poses."""
    bottom = torch.zeros(pose.shape[:-2] + (1, 4), dtype=pose.dtype, device=pose.device)
    bottom[..., 0, 3] = 1.0
    return torch.cat([pose, bottom], dim=-2)


def compose(a: Tensor, b: Tensor) -> Tensor:
    """Product of affine poses ``a · b`` (batch dimensions broadcast)."""
    if a.ndim == 3 and b.ndim == 3:
        return torch.baddbmm(F.pad(a[..., 3:], (3, 0)), a[..., :3], b)
    out = torch.matmul(a[..., :3], b)
    return torch.cat([out[..., :3], out[..., 3:] + a[..., 3:]], dim=-1)


def invert(pose: Tensor) -> Tensor:
    """Inverse of affine ``(..., 3, 4)`` rigid poses."""
    rot_t = pose[..., :3].transpose(-1, -2)
    return torch.cat([rot_t, -(rot_t @ pose[..., 3:])], dim=-1)


def _apply_joint(pose: Tensor, module, qj: Tensor) -> Tensor:
    terms = module.linear_terms(qj)
    if terms is None:
        return compose(pose, affine(*module.transform(qj)))
    coeffs, basis, base = terms  # (m, k), (k, 3, 4), (3, 4)
    if pose.ndim == 2:  # constant pose: fold it into the joint's terms
        base = compose(pose, base)
        basis = torch.matmul(pose[:, :3], basis)
        return torch.addmm(base.reshape(12), coeffs, basis.reshape(-1, 12)).view(-1, 3, 4)
    motion = torch.addmm(base.reshape(12), coeffs, basis.reshape(-1, 12)).view(-1, 3, 4)
    return compose(pose, motion)


def run(model, q: Tensor, root_poses, wanted: list[int]) -> list[Tensor | None]:
    """World poses ``(3, 4)`` or ``(m, 3, 4)`` of the frames ``wanted`` (parents first).

    Args:
        model: The :class:`kinid.KinematicModel`.
        q: ``(m, n_dof)`` coordinates in the model's dtype and device.
        root_poses: Frame name → measured ``(m, 4, 4)`` world pose of floating roots, or None.
        wanted: Frame indices to compute, every ancestor included, in increasing order.

    Returns:
        One entry per frame of the model; None for frames not wanted.
    """
    names = model.frame_names
    measured: dict[int, Tensor] = {}
    if root_poses:
        for index in wanted:
            pose = root_poses.get(names[index])
            if pose is not None and index in model._floating:
                pose = torch.as_tensor(pose).to(dtype=q.dtype, device=q.device)
                measured[index] = pose[..., :3, :]
    # every fixed rotation in one call (measured roots excluded: their transform gets no gradient)
    fixed_ids = [i for i in wanted if i not in measured]
    fixed: dict[int, Tensor] = {}
    if fixed_ids:
        transforms = [model.frame_transforms[i] for i in fixed_ids]
        rots = quat_to_matrix(torch.stack([t.quat_raw for t in transforms]))  # (k, 3, 3)
        poses = affine(rots, torch.stack([t.pos for t in transforms]))  # (k, 3, 4)
        fixed = dict(zip(fixed_ids, poses.unbind(0), strict=True))
    world: list[Tensor | None] = [None] * len(names)
    for index in wanted:
        if index in measured:
            world[index] = measured[index]  # replaces the whole chain above it
            continue
        parent = model._parents[index]
        parent_pose = world[parent] if parent >= 0 else None
        pose = fixed[index]
        if parent_pose is not None and parent_pose.ndim == 2:  # constant chain: fold now
            pose, parent_pose = compose(parent_pose, pose), None
        for slot in model._frame_joints[index]:
            module = model.joint_modules[slot.module_index]
            if module.floating:
                continue
            if not slot.columns and slot.mimic is None:  # no DOF: a constant transform
                pose = compose(pose, affine(*module.transform(q[:1, :0]))[0])
                continue
            if slot.mimic is not None:
                leader, gain, offset = slot.mimic
                qj = gain * q[:, leader : leader + 1] + offset
            else:
                qj = q[:, slot.columns[0] : slot.columns[-1] + 1]
            pose = _apply_joint(pose, module, qj)
        world[index] = pose if parent_pose is None else compose(parent_pose, pose)
    return world


def joint_frame_poses(model, q: Tensor | None = None) -> dict[str, Tensor]:
    """:meth:`kinid.KinematicModel.joint_frame_poses`: each joint's frame, world pose at ``q``."""
    dtype, device = model.dtype, model.device
    if q is None:
        q = torch.zeros(model.n_dof, dtype=dtype, device=device)
    q = torch.as_tensor(q).to(dtype=dtype, device=device).reshape(1, model.n_dof)
    return {name: homogeneous(pose) for name, pose in _joint_frames(model, q, False).items()}


def joint_frames(model, q: Tensor) -> dict[str, Tensor]:
    """Each joint's frame at every row of ``q`` ``(m, n_dof)``: ``(m, 3, 4)`` world poses.

    The batched form of :func:`joint_frame_poses` (a playback of a recording's frames).
    """
    return _joint_frames(model, q, True)


def _joint_frames(model, q: Tensor, batched: bool) -> dict[str, Tensor]:
    """Joint name → the affine pose of the frame it acts in.

    ``(m, 3, 4)`` per row of ``q``, or unbatched ``(3, 4)`` for its one row.
    """
    parents = sorted({p for p in model._parents if p >= 0})
    world = model.forward_affine(q, frames=[model.frame_names[i] for i in parents])
    out: dict[str, Tensor] = {}
    eye = torch.eye(3, 4, dtype=q.dtype, device=q.device)
    if batched:
        eye = eye.expand(q.shape[0], 3, 4)

    def pick(value: Tensor) -> Tensor:
        return value if batched else value[0]

    for index, slots in enumerate(model._frame_joints):
        if not slots:
            continue
        parent = model._parents[index]
        pose = eye if parent < 0 else pick(world[model.frame_names[parent]])
        pose = compose(pose, affine(*model.frame_transforms[index]()))
        for slot in slots:
            module = model.joint_modules[slot.module_index]
            out[module.name] = pose
            if module.floating:
                continue
            if slot.mimic is not None:
                leader, gain, offset = slot.mimic
                qj = q[:, leader : leader + 1] * gain + offset
            else:
                qj = q[:, list(slot.columns)]
            rot, trans = module.transform(qj)
            pose = compose(pose, affine(pick(rot), pick(trans)))
    return out
