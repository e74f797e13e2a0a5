"""A learnable fixed rigid transform: unit quaternion (normalised raw 4-vector) plus offset."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from kinid.geometry import np_matrix_to_quat, pose_matrix, quat_to_matrix

__all__ = ["RigidTransform"]


class RigidTransform(torch.nn.Module):
    """Learnable ``(R, t)``; the rotation is the normalised raw quaternion ``quat_raw``.

    Normalising a raw 4-vector keeps the rotation exactly orthonormal and its gradient finite at
    the identity; the raw norm is a harmless gauge that optimisers never drive to zero.

    Args:
        pos: Translation, shape ``(3,)``.
        quat: Rotation (w, x, y, z), shape ``(4,)``.
    """

    def __init__(self, pos: np.ndarray, quat: np.ndarray) -> None:
        super().__init__()
        quat = np.asarray(quat, dtype=np.float64)
        self.quat_raw = torch.nn.Parameter(torch.tensor(quat / np.linalg.norm(quat)))  # (4,)
        self.pos = torch.nn.Parameter(torch.tensor(np.asarray(pos, dtype=np.float64)))  # (3,)

    def forward(self) -> tuple[Tensor, Tensor]:
        """Current ``(R (3, 3), t (3,))``."""
        return quat_to_matrix(self.quat_raw), self.pos

    def numpy(self) -> tuple[np.ndarray, np.ndarray]:
        """Current ``(pos (3,), quat (4,))`` as float64 numpy, quaternion normalised."""
        quat = self.quat_raw.detach().cpu().double().numpy()
        return self.pos.detach().cpu().double().numpy(), quat / np.linalg.norm(quat)

    def matrix(self) -> np.ndarray:
        """Current transform as a float64 ``(4, 4)`` matrix."""
        return pose_matrix(*self.numpy())

    def set_matrix(self, matrix: np.ndarray) -> None:
        """Set the transform (in place, no gradient) from a rigid ``(4, 4)`` matrix."""
        with torch.no_grad():
            dtype, device = self.pos.dtype, self.pos.device
            quat = torch.as_tensor(np_matrix_to_quat(matrix[:3, :3]), dtype=dtype, device=device)
            self.quat_raw.copy_(quat)
            self.pos.copy_(torch.as_tensor(matrix[:3, 3], dtype=dtype, device=device))
