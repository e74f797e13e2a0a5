"""Statistics of a recording: frames, rate, units and, per tracked body, missing share and reach.

:func:`recording_statistics` is what ``kinid data`` prints (as text or JSON).
"""

from __future__ import annotations

import numpy as np

from kinid.recording.recording import Recording

__all__ = ["recording_statistics"]


def recording_statistics(recording: Recording) -> dict:
    """A JSON-friendly description of ``recording``.

    Returns:
        ``format`` (the reader's, from ``meta``), ``frames``, ``rate_hz``, ``units_in_file``,
        ``missing_fraction`` (over all bodies), ``bodies`` (per tracked body its
        ``missing_fraction`` and ``position_range_m``, the largest extent of its positions along
        a world axis, and ``measured``: ``pose`` or ``point``), ``joints`` (per joint reading
        its ``missing_fraction``, ``min`` and ``max``) and ``meta``.
    """
    joints = {}
    for name, values in recording.joints.items():
        read = values[~np.isnan(values)]
        joints[name] = {
            "missing_fraction": float(np.isnan(values).mean()),
            "min": float(read.min()),
            "max": float(read.max()),
        }
    return {
        "format": recording.meta.get("format"),
        "frames": recording.n_frames,
        "rate_hz": recording.rate(),
        "units_in_file": recording.units,
        "missing_fraction": recording.missing_fraction(),
        "bodies": {
            name: {
                "missing_fraction": float(1.0 - flags.mean()),
                "position_range_m": float(
                    np.nanmax(np.ptp(recording.positions(name)[flags], axis=0))
                ),
                "measured": "point" if name in recording.points else "pose",
            }
            for name, flags in recording.tracked().items()
        },
        "joints": joints,
        "meta": recording.meta,
    }
