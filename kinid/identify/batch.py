"""The frames one training or evaluation step sees: measured poses, masks, frame indices, times."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

__all__ = ["Batch"]


@dataclass
class Batch:
    """Frames fed to an encoder and the loss.

    Attributes:
        world: ``(b, n, 3, 4)`` measured poses (zeros where not measured).
        relative: ``(b, n, 3, 4)`` poses in the anchor's measured frame (``world`` when the chain
            has no anchor), zeros where not measured.
        mask: ``(b, n)`` True where measured.
        anchor: ``(b, 3, 4)`` measured anchor pose, or None for a registered chain.
        index: ``(b,)`` position of each frame in the training set, ``-1`` for other frames.
        frames: ``(b,)`` frame numbers in the recording.
        time: ``(b,)`` float64 time stamps in seconds (the recording's), or None when the
            recording has none.
        readings: ``(b, n_dof)`` raw joint readings, NaN where a coordinate is not measured, or
            None when the recording has none.
        reading_rates: ``(b, n_dof)`` the readings' rates of change per second, when the run
            estimates their time offsets (else None).
    """

    world: Tensor
    relative: Tensor
    mask: Tensor
    anchor: Tensor | None
    index: Tensor
    frames: Tensor
    time: Tensor | None = None
    readings: Tensor | None = None
    reading_rates: Tensor | None = None

    def __len__(self) -> int:
        return self.world.shape[0]

    def __getitem__(self, rows: slice | Tensor) -> Batch:
        """The frames ``rows`` of this batch (a slice or an index tensor)."""
        return Batch(
            world=self.world[rows],
            relative=self.relative[rows],
            mask=self.mask[rows],
            anchor=None if self.anchor is None else self.anchor[rows],
            index=self.index[rows],
            frames=self.frames[rows],
            time=None if self.time is None else self.time[rows],
            readings=None if self.readings is None else self.readings[rows],
            reading_rates=None if self.reading_rates is None else self.reading_rates[rows],
        )
