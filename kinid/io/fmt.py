"""Full-precision number formatting for the model writers."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = ["fmt_float", "fmt_vec", "homogeneous", "translation"]


def fmt_float(value: float) -> str:
    """Shortest string that reads back as exactly ``value`` (``repr`` of a Python float)."""
    value = float(value)
    if value == 0.0:
        return "0"
    return repr(value)


def fmt_vec(values: Iterable[float]) -> str:
    """Space-separated full-precision numbers."""
    return " ".join(fmt_float(v) for v in values)


def homogeneous(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """(4, 4) float64 matrix of a rotation and a translation."""
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = trans
    return out


def translation(vec: Iterable[float]) -> np.ndarray:
    """(4, 4) pure translation."""
    return homogeneous(np.eye(3), np.asarray(list(vec), dtype=np.float64))
