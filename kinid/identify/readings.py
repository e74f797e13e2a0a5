"""Measured joint coordinates: a robot's own joint readings with learnable offsets.

A robot calibration has the arm's encoder readings ``r`` besides the external measurements. A
measured coordinate is not an encoder output: it is

    ``q_j = s_j · r_j + o_j``

with a learnable offset ``o_j`` (the encoder's zero is not the model's) and, opt-in, a
learnable scale ``s_j`` (a gear ratio or encoder resolution that is slightly off; 1 otherwise).
In a frame where a reading is missing (NaN) the coordinate is the encoder's, as for a joint
without readings. :class:`JointReadings` applies this to a full ``(b, n_dof)`` coordinate
matrix; the readings come as a ``(b, n_dof)`` matrix with NaN in the columns (and frames) that
are not measured, so the map is one ``torch.where`` and works under ``vmap`` and forward-mode AD.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

__all__ = ["JOINT_OFFSETS", "JOINT_SCALES", "TIME_OFFSETS", "JointReadings"]

JOINT_OFFSETS = "joint_offsets"
"""Parameter group of the measured coordinates' offsets ``o``."""
JOINT_SCALES = "joint_scales"
"""Parameter group of the measured coordinates' scales ``s`` (learned only when asked for)."""
TIME_OFFSETS = "time_offsets"
"""Parameter group of the readings' time offsets ``δ``, one per stream (seconds)."""


class JointReadings(torch.nn.Module):
    """``q = s · reading + o`` for the measured columns of q.

    Args:
        columns: The q columns that have readings, in order.
        names: Their coordinate names (for the report).
        n_dof: Columns of q.
        learn_scale: Whether the scales are learnable (else fixed at 1).
        dtype: Parameter dtype.
        streams: Per measured column, the stream its readings came in, when their time offsets
            to the frames are estimated (:attr:`time_offset`); None: no time offsets.

    Attributes:
        time_offset: ``(n_streams,)`` seconds, the part of each stream's time offset the
            refinement estimates by linearisation: ``reading(t + base + δ) ≈ reading(t + base) +
            δ · rate``; absent without ``streams``.
        time_base: ``(n_streams,)`` seconds, the offset the readings were last sampled at
            (:meth:`kinid.identify.learning.dataset.PoseDataset.resample_readings`); the offset
            is ``time_base + time_offset``.
    """

    def __init__(
        self,
        columns: Sequence[int],
        names: Sequence[str],
        n_dof: int,
        learn_scale: bool = False,
        dtype: torch.dtype = torch.float64,
        streams: Sequence[str] | None = None,
    ) -> None:
        super().__init__()
        self.names = list(names)
        self.columns = [int(c) for c in columns]
        pick = torch.zeros(len(self.columns), n_dof, dtype=dtype)
        pick[torch.arange(len(self.columns)), torch.tensor(self.columns, dtype=torch.long)] = 1.0
        self.register_buffer("pick", pick, persistent=False)
        self.offset = torch.nn.Parameter(torch.zeros(len(self.columns), dtype=dtype))
        self.scale = torch.nn.Parameter(
            torch.ones(len(self.columns), dtype=dtype), requires_grad=learn_scale
        )
        self.streams: list[str] = [] if streams is None else sorted(set(streams))
        """The streams whose time offsets are estimated (empty: none)."""
        if streams is not None:
            stream_pick = torch.zeros(len(self.streams), n_dof, dtype=dtype)
            for column, stream in zip(self.columns, streams, strict=True):
                stream_pick[self.streams.index(stream), column] = 1.0
            self.register_buffer("stream_pick", stream_pick, persistent=False)
            self.time_offset = torch.nn.Parameter(torch.zeros(len(self.streams), dtype=dtype))
            self.register_buffer("time_base", torch.zeros(len(self.streams), dtype=torch.float64))

    def stream_of(self, name: str) -> str | None:
        """The stream of the measured coordinate ``name`` (None without time offsets)."""
        if not self.streams:
            return None
        column = self.columns[self.names.index(name)]
        return self.streams[int(self.stream_pick[:, column].argmax())]

    def time_offsets(self) -> dict[str, float]:
        """Stream → its time offset in seconds (``time_base + time_offset``)."""
        if not self.streams:
            return {}
        total = self.time_base + self.time_offset.detach().double().cpu()
        return dict(zip(self.streams, total.tolist(), strict=True))

    def forward(self, q: Tensor, readings: Tensor, rates: Tensor | None = None) -> Tensor:
        """The coordinates with every available reading applied.

        Args:
            q: ``(b, n_dof)`` coordinates (the encoder's, or the refinement's).
            readings: ``(b, n_dof)`` raw readings, NaN where a column is not measured.
            rates: ``(b, n_dof)`` the readings' rates of change (per second), with time offsets:
                the readings are then ``readings + δ · rates`` (:attr:`time_offset`).

        Returns:
            ``(b, n_dof)``: ``s · reading + o`` where a reading exists, ``q`` elsewhere.
        """
        measured = ~torch.isnan(readings)
        offset = self.offset @ self.pick
        scale = self.scale @ self.pick + (1.0 - self.pick.sum(0))
        raw = torch.nan_to_num(readings)
        if rates is not None and self.streams:
            raw = raw + torch.nan_to_num(rates) * (self.time_offset @ self.stream_pick)
        value = raw * scale + offset
        return torch.where(measured, value, q)

    def raw_zero(self, q: Tensor) -> Tensor:
        """``q`` with every measured column at its reading 0 (its offset): the calibrated zero."""
        measured = self.pick.sum(0) > 0
        return torch.where(measured, self.offset @ self.pick, q)
