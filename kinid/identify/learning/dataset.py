"""A recording laid out for training: pose tensors, masks, the train/validation split, batches.

Frames are usable when the anchor (if any) and at least one other body were measured (and, in a
calibration, when the joint readings cover them: :func:`read_where_needed`); a body
missing in a usable frame is masked out of the loss, not dropped with the whole frame. The
validation set is the last ``val_fraction`` of the usable frames in time order, as in the reference.

An epoch is either shuffled frames (:meth:`PoseDataset.train_batches`) or shuffled windows of
consecutive training frames (:meth:`PoseDataset.train_windows`), for regularizers that look at
the motion in time. Consecutive means next in the training set in time order: a frame that is
not usable is skipped, so a window may span a gap, which its frames' time stamps show.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from kinid.errors import DataError
from kinid.identify.batch import Batch
from kinid.identify.chain import TrackedChain
from kinid.model import kernel
from kinid.recording.recording import Recording

__all__ = ["PoseDataset", "MIN_TRAIN_FRAMES", "evenly_spaced"]

MIN_TRAIN_FRAMES = 20
"""Fewest usable training frames an identification accepts."""


EDGE_S = 0.1
"""With time offsets estimated, frames this close (seconds) to either end of a reading stream
are not used: a shift of the readings there would leave them without readings."""


def read_where_needed(recording: Recording, chain: TrackedChain) -> np.ndarray:
    """``(m,)`` False for the frames a calibration cannot use for want of joint readings.

    In a calibration whose readings give every coordinate in most frames (at least half), a
    frame with no reading at all (a tracker sample before the robot's first joint state) is not
    used: its angles would be the encoder's, which such a run does not train. With time offsets
    estimated, neither are the frames within :data:`EDGE_S` of the ends of a reading stream.
    """
    keep = np.ones(recording.n_frames, dtype=bool)
    if chain.readings is None:
        return keep
    read = np.stack([~np.isnan(recording.joints[n]) for n in chain.readings.names], axis=1)
    if read.all(axis=1).mean() >= 0.5:
        keep &= read.any(axis=1)
    if chain.readings.streams and recording.time is not None:
        for name in chain.readings.names:
            stream = recording.joint_streams.get(name)
            if stream is not None and stream.times.size:
                inside = (recording.time >= stream.times[0] + EDGE_S) & (
                    recording.time <= stream.times[-1] - EDGE_S
                )
                keep &= inside
    return keep


def _measured(recording: Recording, name: str) -> np.ndarray:
    """``(m, 3, 4)`` measured poses of a body; a point-tracked one with the identity rotation."""
    if name in recording.poses:
        return recording.poses[name][:, :3, :]
    points = recording.points[name]
    out = np.zeros((points.shape[0], 3, 4))
    out[:, :, :3] = np.eye(3)
    out[:, :, 3] = points
    out[np.isnan(points).any(axis=1)] = np.nan
    return out


def evenly_spaced(frames: np.ndarray, most: int) -> np.ndarray:
    """At most ``most`` of ``frames``, evenly spaced in the array (all when there are no more)."""
    if len(frames) <= most:
        return frames
    pick = np.linspace(0, len(frames) - 1, most).round().astype(int)
    return frames[np.unique(pick)]


class PoseDataset:
    """The recording as tensors, split into training and validation frames.

    Args:
        recording: The measured poses (bodies already renamed to model names).
        chain: The decoder, which fixes the body order and the anchor.
        val_fraction: Share of the usable frames (the last ones in time) held out.
        dtype: Tensor dtype.

    Attributes:
        train_frames: ``(n_train,)`` the training frames' numbers, sorted (``Batch.index`` is
            the position in this array).
        train_order: ``(n_train,)`` the same frames in time order.
        val_frames: The validation frames' numbers, sorted.
        time: ``(m,)`` float64 time stamps in seconds, or None when the recording has none.

    Raises:
        DataError: The anchor is never measured with another body, or fewer than
            :data:`MIN_TRAIN_FRAMES` usable training frames (or no validation frame) remain.
    """

    def __init__(
        self,
        recording: Recording,
        chain: TrackedChain,
        val_fraction: float = 0.1,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        self.recording = recording
        self.bodies = chain.bodies
        self.points = [self.bodies.index(name) for name in chain.points]
        """Columns of the bodies measured by position only."""
        poses = np.stack([_measured(recording, name) for name in self.bodies], axis=1)
        measured = ~np.isnan(poses[..., 0, 0])  # (m, n)
        poses = np.where(measured[..., None, None], poses, 0.0)
        self.anchor = chain.anchor
        others = measured.copy()
        if self.anchor is not None:
            others[:, self.anchor] = False
            usable = measured[:, self.anchor] & others.any(axis=1)
        else:
            usable = measured.any(axis=1)
        usable &= read_where_needed(recording, chain)
        where = {"path": recording.source}
        if not usable.any():
            reason = (
                f"no frame measures the anchor {chain.anchor_name!r} together with another body"
                if self.anchor is not None
                else "every frame is missing"
            )
            raise DataError(reason, **where)
        order = np.arange(recording.n_frames)
        if recording.time is not None:
            order = np.argsort(recording.time, kind="stable")
        ordered = order[usable[order]]
        n_val = int(round(val_fraction * len(ordered))) if val_fraction > 0 else 0
        if val_fraction > 0:
            n_val = max(n_val, 1)
        self.train_order = ordered[: len(ordered) - n_val]
        self.train_frames = np.sort(self.train_order)
        self.val_frames = np.sort(ordered[len(ordered) - n_val :])
        if len(self.train_frames) < MIN_TRAIN_FRAMES:
            raise DataError(
                f"only {len(self.train_frames)} usable training frames (of {recording.n_frames}); "
                f"at least {MIN_TRAIN_FRAMES} are needed",
                **where,
            )
        self.usable = usable
        self.time: Tensor | None = None
        if recording.time is not None:
            self.time = torch.tensor(np.asarray(recording.time, dtype=np.float64))
        self.world = torch.tensor(poses, dtype=dtype)
        self.mask = torch.tensor(measured)
        self.readings: Tensor | None = None
        """``(m, n_dof)`` raw joint readings, NaN where not measured (None without readings)."""
        if chain.readings is not None:
            readings = np.full((recording.n_frames, chain.model.n_dof), np.nan)
            for column, name in zip(chain.readings.columns, chain.readings.names, strict=True):
                readings[:, column] = recording.joints[name]
            self.readings = torch.tensor(readings, dtype=dtype)
        self.reading_rates: Tensor | None = None
        """``(m, n_dof)`` the readings' rates of change per second, when their time offsets are
        estimated (the readings are then sampled at the frame times plus each stream's offset:
        :meth:`resample_readings`)."""
        self._dtype = dtype
        if chain.readings is not None and chain.readings.streams:
            self.resample_readings(chain)
        if self.anchor is not None:
            inverse = kernel.invert(self.world[:, self.anchor]).unsqueeze(1)  # (m, 1, 3, 4)
            self.relative = kernel.compose(inverse, self.world) * self.mask[..., None, None]
        else:
            self.relative = self.world
        self._train_index = np.full(recording.n_frames, -1, dtype=np.int64)
        self._train_index[self.train_frames] = np.arange(len(self.train_frames))

    @property
    def n_bodies(self) -> int:
        """Number of tracked bodies."""
        return len(self.bodies)

    def batch(self, frames: np.ndarray | Tensor, device: torch.device | str = "cpu") -> Batch:
        """The frames ``frames`` (recording frame numbers) as a :class:`Batch` on ``device``."""
        frames = torch.as_tensor(np.asarray(frames), dtype=torch.long)
        anchor = None if self.anchor is None else self.world[frames, self.anchor].to(device)
        rates = self.reading_rates
        return Batch(
            world=self.world[frames].to(device),
            relative=self.relative[frames].to(device),
            mask=self.mask[frames].to(device),
            anchor=anchor,
            index=torch.as_tensor(self._train_index[frames.numpy()]).to(device),
            frames=frames.to(device),
            time=None if self.time is None else self.time[frames].to(device),
            readings=None if self.readings is None else self.readings[frames].to(device),
            reading_rates=None if rates is None else rates[frames].to(device),
        )

    def resample_readings(self, chain: TrackedChain) -> None:
        """Sample the readings (and their rates) again at the chain's time offsets."""
        from kinid.identify.time_offsets import resample

        values, rates = resample(self.recording, chain.readings, chain.model.n_dof)
        self.readings = torch.tensor(values, dtype=self._dtype)
        self.reading_rates = torch.tensor(rates, dtype=self._dtype)

    def train_batches(self, batch_size: int, generator: torch.Generator) -> list[np.ndarray]:
        """One epoch of shuffled training frame numbers, in chunks of ``batch_size``."""
        order = torch.randperm(len(self.train_frames), generator=generator).numpy()
        frames = self.train_frames[order]
        return [frames[i : i + batch_size] for i in range(0, len(frames), batch_size)]

    def train_windows(
        self, length: int, batch_size: int, generator: torch.Generator
    ) -> list[np.ndarray]:
        """One epoch of shuffled windows of ``length`` consecutive training frames.

        The windows tile :attr:`train_order` from a random phase ``p`` in ``[0, length)``: they
        start at ``p - length, p, p + length, ...``, clipped into ``[0, n_train - length]``, so
        every training frame is in a window each epoch (the first and last windows may overlap
        their neighbours) and the borders move from epoch to epoch. The windows are shuffled and
        grouped ``max(1, batch_size // length)`` to a batch. ``length`` is capped at the number
        of training frames. The draws (the phase, then one permutation of the windows) come
        from ``generator``.

        Returns:
            ``(w, length)`` arrays of recording frame numbers, row ``k`` one window in time
            order.
        """
        n = len(self.train_order)
        length = max(1, min(int(length), n))
        phase = int(torch.randint(length, (1,), generator=generator))
        starts = np.unique(np.clip(np.arange(phase - length, n, length), 0, n - length))
        order = torch.randperm(len(starts), generator=generator).numpy()
        windows = self.train_order[starts[order][:, None] + np.arange(length)]  # (w, length)
        per = max(1, batch_size // length)
        return [windows[i : i + per] for i in range(0, len(windows), per)]
