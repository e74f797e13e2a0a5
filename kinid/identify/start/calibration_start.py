"""The start of a robot calibration: trackers and registration placed from the joint readings.

When the readings give every coordinate, the model at the readings (offsets 0) predicts where
every tracked body is, up to what the run identifies: the registration of a chain without a
tracked root, the tracker offsets, the reflector positions of point-tracked bodies. Each of
those has a closed form given the others, so alternating them (until no tracker moves by a
nanometre, at most :data:`ALTERNATIONS` rounds) places them all:

- the registration: the rigid fit (Kabsch) of the predicted tracked positions to the measured
  ones over every frame (for an anchored chain, in the anchor's measured frame: the inverse of
  the anchor's tracker offset);
- a tracker's (or a reflector's) point on its body: the linear least-squares ``c`` with
  ``R_f c + t_f = measured_f``; a pose-tracked body's tracker rotation: the mean (projected
  onto SO(3)) of the correction ``predicted⁻¹ · measured`` over the frames.

The start model's geometry (the robot's nominal one) is kept: a calibration corrects it by
little, and the refinement does that.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from kinid.geometry import np_nearest_rotation
from kinid.model import kernel
from kinid.recording.formats.c3d_clusters import fit_cluster_poses

if TYPE_CHECKING:
    from kinid.identify.run import IdentifyRun

__all__ = ["ALTERNATIONS", "MIN_READ_FRAMES", "calibration_start"]

MIN_READ_FRAMES = 10
"""Fewest training frames with every coordinate read that the calibration start needs."""
ALTERNATIONS = 200
"""Most rounds of registration, trackers and reflectors (each is exact given the others)."""
SETTLED_M = 1e-9
"""The rounds stop once no tracker origin moves by more than this (metres)."""


def _kabsch(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(4, 4)`` rigid ``T`` minimising ``Σ |T·source - target|²`` (``(k, 3)`` points).

    The identity when the points are degenerate (collinear): the rounds then go on from the
    trackers alone.
    """
    fitted, _ = fit_cluster_poses(source, target[None])
    return np.eye(4) if np.isnan(fitted[0]).any() else fitted[0]


def calibration_start(run: IdentifyRun) -> dict | None:
    """Place trackers, reflectors and the registration from the readings (in place).

    Returns:
        ``{"method": "readings", "frames": n, "position_rms_mm": ...}`` (the start's RMS
        position error over the frames used), or None when the readings do not give every
        coordinate in :data:`MIN_READ_FRAMES` training frames (the run then starts as without
        readings).
    """
    chain, dataset, model = run.chain, run.dataset, run.model
    if dataset.readings is None:
        return None
    frames = dataset.train_frames
    complete = ~dataset.readings[frames].isnan().any(dim=1)
    frames = frames[complete.numpy()]
    if len(frames) < MIN_READ_FRAMES:
        return None
    batch = dataset.batch(frames, model.device)
    index = {name: i for i, name in enumerate(model.frame_names)}
    trackers = [model.frame_transforms[index[t]] for t in chain.trackers]
    mask = batch.mask.cpu().numpy().copy()
    # an anchored chain is a registered one in the anchor's measured frame: the constant
    # registration is the inverse of the anchor's tracker offset
    measured = kernel.homogeneous(batch.relative).detach().cpu().double().numpy()  # (b, n, 4, 4)
    with torch.no_grad():
        q = chain.joint_values(torch.zeros_like(batch.readings), batch.readings)
        bodies = model.forward_affine(q, frames=chain.bodies)  # body frames, model world
        stacked = torch.stack([bodies[name] for name in chain.bodies], dim=1)
        body_poses = kernel.homogeneous(stacked).cpu().double().numpy()
    if chain.anchor is not None:
        body_poses = np.linalg.inv(body_poses[:, chain.anchor : chain.anchor + 1]) @ body_poses
        mask[:, chain.anchor] = False
    registration = np.eye(4)
    previous = None
    for _ in range(ALTERNATIONS):
        origins = np.stack([t.matrix()[:, 3] for t in trackers])  # (n, 4)
        if previous is not None and np.abs(origins - previous).max() < SETTLED_M:
            break
        previous = origins
        source = np.einsum("bnij,nj->bni", body_poses, origins)[..., :3]
        registration = _kabsch(source[mask], measured[..., :3, 3][mask])
        for i in range(len(chain.bodies)):
            rows = mask[:, i]
            if rows.any():
                trackers[i].set_matrix(
                    _tracker(registration @ body_poses[rows, i], measured[rows, i], trackers[i])
                )
    if chain.anchor is None:
        chain.registration.set_matrix(registration)
    else:
        trackers[chain.anchor].set_matrix(np.linalg.inv(registration))
    with torch.no_grad():
        pred = chain(q, batch.anchor, batch.readings).cpu().double().numpy()
    world = batch.world.detach().cpu().double().numpy()
    error = np.linalg.norm(pred[..., 3] - world[..., 3], axis=-1)[mask]
    return {
        "method": "readings",
        "frames": int(len(frames)),
        "position_rms_mm": float(1e3 * np.sqrt(np.mean(error**2))),
    }


def _tracker(world: np.ndarray, measured: np.ndarray, tracker) -> np.ndarray:
    """The tracker offset that best maps the body's ``world`` frames onto the ``measured`` ones.

    Its position is the least-squares point ``c`` with ``R_f c + t_f = measured_f``; its
    rotation the mean correction projected onto SO(3), kept as it is for a point-tracked body
    (whose tracker rotation is fixed).
    """
    target = measured[:, :3, 3] - world[:, :3, 3]
    point = np.linalg.lstsq(world[:, :3, :3].reshape(-1, 3), target.reshape(-1), rcond=None)[0]
    offset = tracker.matrix()
    if not tracker.pos.requires_grad:
        return offset  # a tracker the run does not learn (--learn without tracker_offsets)
    if tracker.quat_raw.requires_grad:
        correction = np.swapaxes(world[:, :3, :3], 1, 2) @ measured[:, :3, :3]
        offset[:3, :3] = np_nearest_rotation(correction.mean(0))
    offset[:3, 3] = point
    return offset
