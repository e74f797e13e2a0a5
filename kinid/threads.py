"""CPU threads for torch: no more than the cores this process may use, and no busy-waiting.

Two things make a torch run on a shared CPU slow out of proportion to the load:

- **Spinning.** torch's CPU build runs its parallel regions on OpenMP, whose idle threads spin
  (busy-wait) for a while before they sleep. With another CPU-heavy process on the machine a
  spinning thread takes the core the busy one needs, and a step of the autoencoder took 7× as long
  with 2 threads as with 1 on a loaded 2-core machine (``benchmarks/bench_load.py``).
  :func:`passive_openmp` sets ``OMP_WAIT_POLICY=PASSIVE`` (idle threads sleep) unless the user set
  it; OpenMP reads it once, when torch's library loads, so :mod:`kinid` calls it before it first
  imports torch.
- **Threads that do not pay.** kinid's operations are small (mini-batches of 256 frames, a few
  bodies): with two threads, even waiting passively, waking the second thread for each of them
  cost more than it saved. ``benchmarks/bench_speed.py`` on the 2-core machine, one thread
  against two: the demo 15.9 s against 15.5 s, the real hand 24.8 s against 28.0 s, the finger
  12.6 s against 16.3 s, the 1-DOF knee 6.7 s against 9.1 s, at half the CPU time. So the command
  line runs torch on :data:`DEFAULT_THREADS` thread unless told otherwise, and never on more
  threads than the cores this process may run on (:func:`available_cores`: its affinity, a
  container's CPU quota), which torch's own default (one per physical core of the machine) can
  exceed.

``KINID_THREADS`` (or ``kinid identify --threads``) sets the count explicitly (capped the same
way only when it is not given).

The command line does not import torch for commands that need no tensors (``kinid plugins``,
``kinid data``...): it calls :func:`configure_threads_on_import`, which checks the count at once
and sets it when torch is first imported (at once when it already is).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import math
import os
import sys
from importlib.machinery import ModuleSpec
from pathlib import Path
from types import ModuleType

__all__ = [
    "DEFAULT_THREADS",
    "THREADS_ENV",
    "available_cores",
    "configure_threads",
    "configure_threads_on_import",
    "passive_openmp",
    "thread_count",
]

THREADS_ENV = "KINID_THREADS"
"""Environment variable with the number of torch threads kinid uses."""
DEFAULT_THREADS = 1
"""torch threads of a ``kinid`` command when neither ``--threads`` nor ``KINID_THREADS`` says."""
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


def thread_count(threads: int | None = None) -> int:
    """The torch thread count :func:`configure_threads` sets, without importing torch.

    Args:
        threads: The count; None takes ``KINID_THREADS`` when set, else
            :data:`DEFAULT_THREADS` capped at :func:`available_cores`.

    Raises:
        ConfigError: ``threads`` (or ``KINID_THREADS``) is not a positive integer.
    """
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
            threads = min(DEFAULT_THREADS, available_cores())
    if threads < 1:
        raise ConfigError(f"threads must be a positive number, got {threads}")
    return threads


def configure_threads(threads: int | None = None) -> int:
    """Set torch's intra-op thread count and return it (importing torch).

    Args:
        threads: The count; None takes ``KINID_THREADS`` when set, else
            :data:`DEFAULT_THREADS` capped at :func:`available_cores`.

    Raises:
        ConfigError: ``threads`` (or ``KINID_THREADS``) is not a positive integer.
    """
    count = thread_count(threads)
    import torch

    _set_threads(torch, count)
    return count


def configure_threads_on_import(threads: int | None = None, module: str = "torch") -> int:
    """Check the thread count now and set it when torch is first imported (now if it is).

    Args:
        threads: As for :func:`configure_threads`.
        module: The module whose ``set_num_threads`` is called (torch; a test's stand-in).

    Returns:
        The count.

    Raises:
        ConfigError: ``threads`` (or ``KINID_THREADS``) is not a positive integer.
    """
    count = thread_count(threads)
    loaded = sys.modules.get(module)
    if loaded is not None:
        _set_threads(loaded, count)
        return count
    for finder in sys.meta_path:
        if isinstance(finder, _SetThreadsOnImport) and finder.module == module:
            finder.threads = count
            return count
    sys.meta_path.insert(0, _SetThreadsOnImport(module, count))
    return count


def _set_threads(torch: ModuleType, threads: int) -> None:
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


class _SetThreadsOnImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself: it wraps the loader of ``module`` to set its threads once loaded."""

    def __init__(self, module: str, threads: int) -> None:
        self.module = module
        self.threads = threads

    def find_spec(
        self, fullname: str, path: object = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if fullname != self.module:
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)  # by the finders after this one
        if spec is not None and spec.loader is not None:
            spec.loader = _ThenSetThreads(spec.loader, self.threads)
        return spec


class _ThenSetThreads(importlib.abc.Loader):
    """Runs the real loader (restored as the module's own), then sets the thread count."""

    def __init__(self, loader: importlib.abc.Loader, threads: int) -> None:
        self.loader = loader
        self.threads = threads

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        module.__loader__ = self.loader
        if module.__spec__ is not None:
            module.__spec__.loader = self.loader
        self.loader.exec_module(module)
        _set_threads(module, self.threads)
