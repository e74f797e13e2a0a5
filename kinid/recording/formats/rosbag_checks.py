"""Checks on a ROS bag's messages for the ``rosbag`` format (see its module docstring).

A hostile bag is either refused in one line naming the topic (a topic whose type changes, a
topic whose listed messages cannot be read) or read as it is with what was done said in
``meta["bag_checks"]`` (stamps going backwards are sorted, duplicate stamps are dropped, a
NaN/inf value or an all-zero quaternion is a missing sample).
"""

from __future__ import annotations

import numpy as np

from kinid.errors import DataError

__all__ = ["check_types", "check_counts", "deserialized", "cleaned", "notes"]


def check_types(connections, read: tuple[str, ...]) -> None:
    """Refuse a topic read by kinid that has several message types in the bag."""
    types: dict[str, set[str]] = {}
    for connection in connections:
        types.setdefault(connection.topic, set()).add(connection.msgtype)
    for topic, found in sorted(types.items()):
        if len(found) > 1 and found & set(read):
            raise DataError(
                f"topic {topic}: its type changes ({', '.join(sorted(found))}); kinid reads one "
                "type per topic: record them on separate topics"
            )


def deserialized(reader, raw: bytes, topic: str, msgtype: str):
    """``raw`` deserialized by ``reader`` (rosbags' AnyReader), or an error naming the topic."""
    try:
        return reader.deserialize(raw, msgtype)
    except Exception as exc:  # a CDR / ROS 1 payload that is not a message of its type
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise DataError(
            f"topic {topic}: a {msgtype} message does not deserialize ({text})"
        ) from None


def check_counts(connections, counted: dict[str, int]) -> list[str]:
    """Compare the messages read per topic with those the bag lists (its index, metadata.yaml).

    A topic listing messages of which none could be read is an error; any other difference is
    returned as a note (the messages read are the ones used).
    """
    listed: dict[str, int] = {}
    for connection in connections:
        listed[connection.topic] = listed.get(connection.topic, 0) + int(connection.msgcount)
    out = []
    for topic, n in sorted(listed.items()):
        got = counted.get(topic, 0)
        if got == n:
            continue
        if got == 0:
            raise DataError(
                f"topic {topic}: the bag lists {n} messages and none could be read (a corrupt "
                "storage file, or a metadata.yaml that does not match it)"
            )
        out.append(f"{topic} lists {n} messages, {got} read")
    return out


def cleaned(times: np.ndarray, rows: np.ndarray, kind: str):
    """Stamps (ns, unique, increasing), their value rows and what was done to get them.

    Stamps going backwards are sorted; of messages with one stamp the first usable one is kept;
    a row with a NaN/inf value or an all-zero quaternion (an unset pose) becomes NaN (a missing
    sample); quaternions are normalised.

    Args:
        times: ``(n,)`` int64 stamps (ns) as read.
        rows: ``(n, width)`` float64 values as read, changed in place (NaN rows, normalised
            quaternions); a bag read in order is returned as it is, without a copy.
        kind: ``"pose"``, ``"point"`` or ``"joint"``.
    """
    steps = np.diff(times)
    backwards = 0
    if (steps < 0).any():
        backwards = int((times[1:] < np.maximum.accumulate(times)[:-1]).sum())
    bad = ~np.isfinite(rows).all(axis=1)
    zero = np.zeros_like(bad)
    if kind == "pose":
        norms = np.linalg.norm(np.where(bad[:, None], 1.0, rows[:, 3:]), axis=1)
        zero = (norms == 0) & ~bad
        rows[:, 3:] /= np.where(zero | bad, 1.0, norms)[:, None]
    missing = bad | zero
    rows[missing] = np.nan
    duplicates = 0
    if (steps <= 0).any():  # out of order or repeated: by stamp, a usable message first
        order = np.lexsort((missing, times))
        times, rows = times[order], rows[order]
        keep = np.concatenate([[True], np.diff(times) > 0])
        duplicates = int((~keep).sum())
        times, rows = times[keep], rows[keep]
    done = {
        "stamps_out_of_order": backwards,
        "duplicate_stamps": duplicates,
        "non_finite": int(bad.sum()),
        "zero_quaternions": int(zero.sum()),
    }
    return times, rows, {k: v for k, v in done.items() if v}


WORDS = {
    "stamps_out_of_order": "stamps going backwards (sorted)",
    "duplicate_stamps": "duplicate stamps (dropped)",
    "non_finite": "NaN/inf samples (missing)",
    "zero_quaternions": "zero quaternions (missing)",
}


def notes(done: dict[str, dict[str, int]]) -> list[str]:
    """One phrase per stream with something done: ``/flange: 2 NaN/inf messages (missing)``."""
    return [
        f"{name}: " + ", ".join(f"{n} {WORDS[k]}" for k, n in counts.items())
        for name, counts in done.items()
        if counts
    ]
