"""kinid's version and the versions of what a run depends on."""

from __future__ import annotations

import platform
import sys
from importlib import metadata

__all__ = ["__version__", "versions"]

try:
    __version__ = metadata.version("kinid")
except metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"


def versions() -> dict[str, str]:
    """Versions of Python, the platform and the libraries a run depends on."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for dist in ("kinid", "torch", "numpy", "pytorch-kinematics", "mujoco", "yourdfpy", "pluggy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out
