"""Full-precision text of numbers for model files and recordings (reads back exactly)."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["fmt_float", "fmt_vec"]


def fmt_float(value: float) -> str:
    """Shortest string that reads back as exactly ``value`` (``repr`` of a Python float)."""
    value = float(value)
    if value == 0.0:
        return "0"
    return repr(value)


def fmt_vec(values: Iterable[float]) -> str:
    """Space-separated full-precision numbers."""
    return " ".join(fmt_float(v) for v in values)
