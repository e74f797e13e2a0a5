"""Reading a finished run's files back: ``report.json``, the start model and the recording.

One home for ``kinid plot``, ``kinid show RUN``, ``kinid report`` and :mod:`kinid.view`: a
damaged JSON file is one line, and an input is looked for at the absolute path the run
recorded, the path as given, and that path relative to the run directory and to its parent (a
run copied off the machine it ran on).
"""

from __future__ import annotations

import json
from pathlib import Path

from kinid.errors import DataError

__all__ = ["find_input", "model_options", "read_json"]


def read_json(path: Path, kind: type):
    """The JSON in ``path``, of type ``kind``; a damaged file is one line."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        reason = "it is empty" if path.exists() and path.stat().st_size == 0 else exc
        raise DataError(
            f"is damaged ({reason}); rerun the command that wrote it", path=path
        ) from None
    if not isinstance(data, kind):
        raise DataError(f"is damaged (not a JSON {kind.__name__})", path=path)
    return data


def find_input(directory: Path, entry: dict, what: str = "input") -> Path:
    """The file a ``report.json`` section (``model``, ``data``) names, from any directory.

    Raises:
        DataError: Found nowhere (the message names ``what`` and every place looked).
    """
    given = Path(entry["source"])
    candidates = [Path(entry["source_abs"])] if entry.get("source_abs") else []
    candidates += [given, directory / given, directory.parent / given]
    for candidate in candidates:
        if candidate.exists():
            return candidate
    raise DataError(
        f"cannot find the run's {what} {str(given)!r} (looked at "
        + ", ".join(str(c) for c in dict.fromkeys(candidates))
        + ")",
        path=directory / "report.json",
    )


def model_options(section: dict) -> dict:
    """:func:`kinid.load_robot`'s keywords that read a run's model as the run read it (xacro)."""
    record = section.get("xacro")
    if not isinstance(record, dict):
        return {}
    return {"xacro_args": record.get("args") or {}, "packages": record.get("packages") or {}}
