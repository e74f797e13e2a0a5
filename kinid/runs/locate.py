"""Where a run's start model is now: the run may have been copied off the machine it ran on."""

from __future__ import annotations

from pathlib import Path

__all__ = ["find_run_model"]


def find_run_model(directory: Path, entry: dict) -> Path:
    """The run's start model, from any working directory.

    Tried in order: the absolute path the run recorded, the path as given (from here), and that
    path relative to the run directory and to its parent.
    """
    from kinid.errors import DataError

    given = Path(entry["source"])
    candidates = [Path(entry["source_abs"])] if entry.get("source_abs") else []
    candidates += [given, directory / given, directory.parent / given]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise DataError(
        f"cannot find the run's model {str(given)!r} (looked at "
        + ", ".join(str(c) for c in dict.fromkeys(candidates))
        + ")",
        path=directory / "report.json",
    )
