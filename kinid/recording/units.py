"""Length units of recordings: the one table of units and their spellings.

A recording's positions are stored in metres. A file says (or the user says) which unit its
numbers are in: one of :data:`UNIT_SCALES` (``m``, ``cm``, ``mm``), or a spelling of one in
:data:`UNIT_ALIASES` (``Millimeters``, ``metre``...), as Motive's ``Length Units`` and C3D's
``POINT:UNITS`` write them. :func:`resolve_unit` picks the unit of a file from both.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from kinid.errors import DataError

__all__ = ["UNIT_SCALES", "UNIT_ALIASES", "check_unit", "resolve_unit"]

UNIT_SCALES: dict[str, float] = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
"""Length units a recording may be given in, as their size in metres."""

_SPELLINGS: dict[str, tuple[str, ...]] = {
    "mm": ("millimeter", "millimeters", "millimetre", "millimetres"),
    "cm": ("centimeter", "centimeters", "centimetre", "centimetres"),
    "m": ("meter", "meters", "metre", "metres"),
}

UNIT_ALIASES: dict[str, str] = {
    alias: unit for unit, spellings in _SPELLINGS.items() for alias in (unit, *spellings)
}
"""How files write a length unit (lower case, stripped) → the kinid unit (a key of
:data:`UNIT_SCALES`)."""


def check_unit(units: str, path: str | Path | None) -> str:
    """Return ``units`` if it is a key of :data:`UNIT_SCALES`.

    Raises:
        DataError: Another unit; the message lists the valid ones.
    """
    if units not in UNIT_SCALES:
        raise DataError(
            f"unknown length unit {units!r}; valid: {', '.join(UNIT_SCALES)}", path=path
        )
    return units


def resolve_unit(
    explicit: str | None,
    found: str | None,
    field: str,
    path: str | Path | None,
    shown: Sequence[str] = ("mm", "cm", "m", "millimeters", "centimeters", "meters"),
) -> str:
    """The length unit of a file: the caller's ``explicit`` one, else the file's ``found`` name.

    Args:
        explicit: ``m``, ``cm`` or ``mm`` given by the user (``units=``, ``--units``), or None.
        found: The unit as the file writes it (``Millimeters``, ``mm``), or None when it has none;
            matched case-insensitively against :data:`UNIT_ALIASES`.
        field: Where the file keeps its unit (``'Length Units'``, ``POINT:UNITS``), for messages.
        path: The file, for messages.
        shown: The spellings an error message lists as valid (the format's own, such as
            Motive's ``Millimeters``); each must be in :data:`UNIT_ALIASES`.

    Raises:
        DataError: An unknown ``explicit`` unit, no unit in the file, or one
            :data:`UNIT_ALIASES` does not know; each says how to pass the unit explicitly.
    """
    if explicit is not None:
        return check_unit(explicit, path)
    if found is None:
        raise DataError(
            f"the file has no {field}; pass the unit of its positions explicitly "
            f"(units=, --units: {', '.join(UNIT_SCALES)})",
            path=path,
        )
    unit = UNIT_ALIASES.get(found.strip().lower())
    if unit is None:
        valid = ", ".join(
            name if name == UNIT_ALIASES[name.lower()] else f"{name} ({UNIT_ALIASES[name.lower()]})"
            for name in shown
        )
        raise DataError(
            f"unsupported {field} {found!r}; valid: {valid}; or pass units= explicitly",
            path=path,
        )
    return unit
