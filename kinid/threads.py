"""CPU threads for torch: no more than the cores this process may use, and no busy-waiting.

Two things make a torch run on a shared CPU slow out of proportion to the load:

- **Spinning.** torch's CPU build runs its parallel regions on OpenMP, whose idle threads spin
  (busy-wait) for a while before they sleep. With another CPU-heavy process on the machine a
  spinning thread takes the core the busy one needs, and a step of the autoencoder took 7× as long
  with 2 threads as with 1 on a loaded 2-core machine (``benchmarks/bench_load.py``).
  :func:`passive_openmp` sets ``OMP_WAIT_POLICY=PASSIVE`` (idle threads sleep) unless the user set
  it; OpenMP reads it once, when torch's library loads, so :mod:`kinid` calls it before it first
  imports torch.
- **More threads than cores.** torch starts one thread per physical core of the machine, not per
  core this process is allowed to run on (a ``taskset``, a container's CPU quota, a batch job's
  allocation). :func:`configure_threads` caps the count at :func:`available_cores`.

``KINID_THREADS`` (or ``kinid identify --threads``) sets the count explicitly.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ["THREADS_ENV", "available_cores", "configure_threads", "passive_openmp"]

THREADS_ENV = "KINID_THREADS"
"""Environment variable with the number of torch threads kinid uses."""
_CGROUP_CPU_MAX = Path("/sys/fs/cgroup/cpu.max")


def passive_openmp() -> None:
    """Make OpenMP's idle threads sleep instead of spin, unless ``OMP_WAIT_POLICY`` is set.

    Only effective before torch (its OpenMP runtime) is loaded in the process.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def available_cores() -> int:
    """The cores this process may run on: its CPU affinity, capped by a cgroup CPU quota."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        cores = os.cpu_count() or 1
    quota = _cgroup_quota()
    if quota is not None:
        cores = min(cores, max(1, math.floor(quota)))
    return max(1, cores)


def _cgroup_quota() -> float | None:
    """CPUs granted by a cgroup v2 quota (``cpu.max``: ``QUOTA PERIOD``), or None for no limit."""
    try:
        quota, period = _CGROUP_CPU_MAX.read_text().split()[:2]
    except (OSError, ValueError):
        return None
    if quota == "max":
        return None
    try:
        return int(quota) / int(period)
    except (ValueError, ZeroDivisionError):
        return None


def configure_threads(threads: int | None = None) -> int:
    """Set torch's intra-op thread count and return it.

    Args:
        threads: The count; None takes ``KINID_THREADS`` when set, else torch's default capped
            at :func:`available_cores`.

    Raises:
        ConfigError: ``threads`` (or ``KINID_THREADS``) is not a positive integer.
    """
    import torch

    from kinid.errors import ConfigError

    if threads is None:
        text = os.environ.get(THREADS_ENV, "").strip()
        if text:
            try:
                threads = int(text)
            except ValueError:
                raise ConfigError(
                    f"{THREADS_ENV}={text!r}: expected a positive number of threads"
                ) from None
            if threads < 1:
                raise ConfigError(f"{THREADS_ENV}={text!r}: expected a positive number of threads")
        else:
            threads = min(torch.get_num_threads(), available_cores())
    if threads < 1:
        raise ConfigError(f"threads must be a positive number, got {threads}")
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    return threads
