"""Claims on a grid's run directories, so that two commands on one ``--out`` never run a run twice.

Before a run is worked on, :func:`try_claim` creates its claim file, ``.NAME.claim`` next to the
run directory ``NAME`` (a run directory is replaced as a whole when it is written, so the claim
lives beside it), with ``O_CREAT | O_EXCL``: of two processes, on one host or on two sharing
the file system, exactly one creates it. The file says who holds it (host, pid and pid
namespace, the grid command's ``host:pid``, a token) and its modification time is the holder's
heartbeat, refreshed by a thread of :class:`Claim` while the run goes on.

A claim is a lease: it expires when its heartbeat is older than the holder's lease time
(:func:`lease_seconds`, ``KINID_GRID_LEASE_S``, default 120 s) or, on the holder's own host,
as soon as its process is gone (a process of another container on that host is judged by
its heartbeat only). An expired claim is taken over by whoever finds it: a
``.NAME.claim.break-TOKEN`` marker, created with ``O_EXCL`` too, lets only one process remove
the dead holder's claim, and the new claim is again created with ``O_EXCL``.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from kinid.errors import ConfigError

__all__ = [
    "DEFAULT_LEASE_S",
    "LEASE_ENV",
    "Claim",
    "Holder",
    "claim_path",
    "current_holder",
    "hold",
    "lease_seconds",
    "owner_label",
    "try_claim",
]

LEASE_ENV = "KINID_GRID_LEASE_S"
"""Environment variable: the lease time of the claims this process makes, in seconds."""
DEFAULT_LEASE_S = 120.0
"""The lease time without :data:`LEASE_ENV`: a claim whose heartbeat is older has expired."""
BEATS_PER_LEASE = 5
"""How many heartbeats a holder gives per lease time."""


def lease_seconds() -> float:
    """The lease time of this process's claims (:data:`LEASE_ENV`, default 120 s).

    Raises:
        ConfigError: The variable is set to anything but a number of seconds > 0.
    """
    text = os.environ.get(LEASE_ENV, "").strip()
    if not text:
        return DEFAULT_LEASE_S
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise ConfigError(
            f"{LEASE_ENV}={text!r}: expected a number of seconds > 0 (how long a grid run's "
            f"claim outlives its last heartbeat; default {DEFAULT_LEASE_S:g})"
        )
    return value


def owner_label() -> str:
    """This process as a claim names it: ``host:pid``."""
    return f"{socket.gethostname()}:{os.getpid()}"


def claim_path(target: str | Path) -> Path:
    """The claim file of ``target`` (a run directory): ``.NAME.claim`` beside it."""
    target = Path(target)
    return target.parent / f".{target.name}.claim"


def _pid_namespace() -> str:
    """This process's pid namespace ("" where unknown): containers on one host have their own."""
    try:
        return str(os.stat("/proc/self/ns/pid").st_ino)
    except OSError:
        return ""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # another user's process, or a pid we may not signal: alive
    return True


@dataclass(frozen=True)
class Holder:
    """Who holds a claim, as its file says.

    Attributes:
        path: The claim file.
        host: The holder's host name ("" when the file was unreadable).
        pid: The holder's process id (0 when unreadable).
        by: The grid command the holder works for, ``host:pid``.
        token: The claim's unique token.
        lease: The holder's lease time in seconds.
        age: Seconds since the holder's last heartbeat.
        pidns: The holder's pid namespace ("" when unknown).
    """

    path: Path
    host: str
    pid: int
    by: str
    token: str
    lease: float
    age: float
    pidns: str = ""

    @property
    def label(self) -> str:
        """``host:pid`` of the grid command holding it (or of the process itself)."""
        return self.by or f"{self.host or '?'}:{self.pid or '?'}"

    def live(self) -> bool:
        """Whether the claim still holds: a recent heartbeat, and a holder that exists."""
        if self.age > self.lease:
            return False
        here = self.host == socket.gethostname() and self.pidns in ("", _pid_namespace())
        if here and self.pid and not _pid_alive(self.pid):
            return False
        return True


def _read(path: Path, lease: float | None = None) -> Holder | None:
    """The claim file's holder, or None when there is no claim file."""
    try:
        with open(path, "rb") as handle:
            mtime = os.fstat(handle.fileno()).st_mtime
            text = handle.read()
    except FileNotFoundError:
        return None
    try:
        body = json.loads(text)
    except ValueError:
        body = None  # its maker died between creating and writing it: its age decides
    body = body if isinstance(body, dict) else {}
    try:
        held_for = float(body.get("lease_s") or lease or lease_seconds())
        pid = int(body.get("pid") or 0)
    except (TypeError, ValueError):
        held_for, pid = lease or lease_seconds(), 0
    return Holder(
        path=path,
        host=str(body.get("host", "")),
        pid=pid,
        by=str(body.get("by", "")),
        token=str(body.get("token", "")),
        lease=held_for,
        age=max(time.time() - mtime, 0.0),
        pidns=str(body.get("pidns", "")),
    )


def current_holder(target: str | Path) -> Holder | None:
    """The live holder of ``target``'s claim, or None when it is free (or expired)."""
    holder = _read(claim_path(target))
    return holder if holder is not None and holder.live() else None


class Claim:
    """A claim this process holds; a context manager that heartbeats it and releases it.

    Attributes:
        path: The claim file.
        info: What the file says (``host``, ``pid``, ``by``, ``token``, ``lease_s``, ``since``).
        took_over: The expired holder this claim replaced, if any.
    """

    def __init__(self, path: Path, info: dict, took_over: Holder | None = None) -> None:
        self.path = path
        self.info = info
        self.took_over = took_over
        self._stop = threading.Event()
        self._lost = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def label(self) -> str:
        """The grid command holding it, ``host:pid``."""
        return self.info["by"]

    def held(self) -> bool:
        """Whether the claim file is still this claim's (not taken over after a lapse)."""
        if self._lost.is_set():
            return False
        holder = _read(self.path)
        if holder is None or holder.token != self.info["token"]:
            self._lost.set()
            return False
        return True

    def beat(self) -> bool:
        """Refresh the heartbeat now; False when the claim was lost."""
        if not self.held():
            return False
        try:
            os.utime(self.path)
        except FileNotFoundError:
            self._lost.set()
            return False
        return True

    def _beat_until_stopped(self) -> None:
        interval = self.info["lease_s"] / BEATS_PER_LEASE
        while not self._stop.wait(interval):
            try:
                if not self.beat():
                    return
            except OSError:
                pass  # a file-system hiccup: the next beat tries again

    def start(self) -> Claim:
        """Start the heartbeat thread."""
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._beat_until_stopped, name=f"claim {self.path.name}", daemon=True
            )
            self._thread.start()
        return self

    def release(self) -> None:
        """Stop the heartbeat and remove the claim file (if it is still this claim's)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        if not self._lost.is_set() and self.held():
            self.path.unlink(missing_ok=True)
        self._lost.set()  # released: never held again

    def __enter__(self) -> Claim:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.release()


def _break(path: Path, stale: Holder) -> bool:
    """Remove the expired claim ``stale``; False when another process is already doing so."""
    marker = path.with_name(f"{path.name}.break-{stale.token or 'unreadable'}")
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    except FileExistsError:
        other = _read(marker, stale.lease)
        if other is not None and other.age > stale.lease:  # its maker died right there
            marker.unlink(missing_ok=True)
        return False
    try:
        current = _read(path, stale.lease)  # the same expired claim (no heartbeat since)?
        if current is not None and current.token == stale.token and not current.live():
            path.unlink(missing_ok=True)
        return True
    finally:
        marker.unlink(missing_ok=True)


def try_claim(
    target: str | Path, *, by: str | None = None, lease: float | None = None
) -> Claim | Holder:
    """Claim ``target`` (a run directory) for this process, atomically.

    Args:
        target: What is claimed (its claim file is :func:`claim_path`; its folder is made).
        by: The grid command this process works for, ``host:pid`` (default: this process).
        lease: The lease time (default :func:`lease_seconds`).

    Returns:
        The :class:`Claim` (not started: use it as a context manager), or the live
        :class:`Holder` of the claim another process holds (or is taking over).
    """
    path = claim_path(target)
    lease = lease or lease_seconds()
    host, pid = socket.gethostname(), os.getpid()
    info = {
        "host": host,
        "pid": pid,
        "pidns": _pid_namespace(),
        "by": by or f"{host}:{pid}",
        "token": uuid.uuid4().hex,
        "lease_s": lease,
        "since": time.time(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    took_over: Holder | None = None
    holder: Holder | None = None
    for _ in range(5):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            holder = _read(path, lease)
            if holder is None:
                continue  # released in between: try again
            if holder.live() or not _break(path, holder):
                return holder
            took_over = holder
            continue
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(json.dumps(info) + "\n")
        return Claim(path, info, took_over)
    return holder or _read(path, lease) or Holder(path, "", 0, "", "", lease, 0.0)


@contextmanager
def hold(
    target: str | Path, *, by: str | None = None, lease: float | None = None, poll: float = 0.2
) -> Iterator[Claim]:
    """Hold ``target``'s claim for the ``with`` block, waiting while another process holds it."""
    while True:
        claim = try_claim(target, by=by, lease=lease)
        if isinstance(claim, Claim):
            break
        time.sleep(poll)
    with claim:
        yield claim
