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

__all__ = ["JOINT_OFFSETS", "JOINT_SCALES", "JointReadings"]

JOINT_OFFSETS = "joint_offsets"
"""Parameter group of the measured coordinates' offsets ``o``."""
JOINT_SCALES = "joint_scales"
"""Parameter group of the measured coordinates' scales ``s`` (learned only when asked for)."""


class JointReadings(torch.nn.Module):
    """``q = s · reading + o`` for the measured columns of q.

    Args:
        columns: The q columns that have readings, in order.
        names: Their coordinate names (for the report).
        n_dof: Columns of q.
        learn_scale: Whether the scales are learnable (else fixed at 1).
        dtype: Parameter dtype.
    """

    def __init__(
        self,
        columns: Sequence[int],
        names: Sequence[str],
        n_dof: int,
        learn_scale: bool = False,
        dtype: torch.dtype = torch.float64,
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

    def forward(self, q: Tensor, readings: Tensor) -> Tensor:
        """The coordinates with every available reading applied.

        Args:
            q: ``(b, n_dof)`` coordinates (the encoder's, or the refinement's).
            readings: ``(b, n_dof)`` raw readings, NaN where a column is not measured.

        Returns:
            ``(b, n_dof)``: ``s · reading + o`` where a reading exists, ``q`` elsewhere.
        """
        measured = ~torch.isnan(readings)
        offset = self.offset @ self.pick
        scale = self.scale @ self.pick + (1.0 - self.pick.sum(0))
        value = torch.nan_to_num(readings) * scale + offset
        return torch.where(measured, value, q)

    def raw_zero(self, q: Tensor) -> Tensor:
        """``q`` with every measured column at its reading 0 (its offset): the calibrated zero."""
        measured = self.pick.sum(0) > 0
        return torch.where(measured, self.offset @ self.pick, q)
