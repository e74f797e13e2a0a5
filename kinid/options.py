"""Parsing of plugin options given as ``KEY=VALUE`` strings on the command line."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

from kinid.errors import ConfigError

__all__ = ["parse_key_values", "parse_options", "as_bool", "as_int_tuple"]


def parse_key_values(items: Iterable[str], option: str) -> dict[str, str]:
    """``["a=1", "b=x"]`` → ``{"a": "1", "b": "x"}``.

    Raises:
        ConfigError: An item without ``=`` or with an empty key (names ``option``).
    """
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"{option}: expected KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def as_bool(text: str) -> bool:
    """``true/false/yes/no/1/0/on/off`` → bool."""
    lowered = text.strip().lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"expected true or false, got {text!r}")


def as_int_tuple(text: str) -> tuple[int, ...]:
    """``"256,128"`` → ``(256, 128)``; every entry must be a positive integer."""
    values = tuple(int(part) for part in text.replace(" ", "").split(",") if part)
    if not values or any(v <= 0 for v in values):
        raise ValueError(f"expected positive integers separated by commas, got {text!r}")
    return values


def parse_options(
    owner: str,
    given: Mapping[str, Any],
    spec: Mapping[str, tuple[Callable[[str], Any], Any]],
) -> dict[str, Any]:
    """Typed options from strings.

    Args:
        owner: Who takes the options, for messages (``"encoder 'mlp'"``).
        given: Option name → value (a string from the CLI, or an already typed value).
        spec: Option name → ``(parser, default)``.

    Returns:
        Every option of ``spec``, parsed or defaulted.

    Raises:
        ConfigError: An unknown option (lists the valid ones) or a value the parser rejects.
    """
    out = {name: default for name, (_, default) in spec.items()}
    for name, value in given.items():
        if name not in spec:
            valid = ", ".join(sorted(spec)) or "(none)"
            raise ConfigError(f"{owner}: unknown option {name!r}; valid options: {valid}")
        parser = spec[name][0]
        if isinstance(value, str):
            try:
                value = parser(value)
            except ValueError as exc:
                raise ConfigError(f"{owner}: option {name}={value!r}: {exc}") from exc
        out[name] = value
    return out
