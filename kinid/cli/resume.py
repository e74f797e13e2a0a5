"""``kinid identify --resume DIR``: the options a run stores and the check of those given again.

A run stores its options in ``run.json`` (:func:`stored_options`); resuming it refuses options
given on the command line that contradict them (:func:`check_resume_options`).
"""

from __future__ import annotations

import json
from pathlib import Path

import click

__all__ = ["RESUME_FREE", "given", "stored_options", "check_resume_options"]

RESUME_FREE = ("resume", "quiet", "checkpoint_every", "threads")
"""Options ``--resume`` accepts with any value (they do not change the result)."""


def given(ctx: click.Context, name: str):
    """The value of option ``name`` when given on the command line (or environment), else None."""
    from click.core import ParameterSource

    source = ctx.get_parameter_source(name)
    if source in (ParameterSource.DEFAULT, None):
        return None
    return ctx.params[name]


def _option_json(value):
    """An option's value as stored in ``run.json`` (paths absolute, tuples as lists)."""
    if isinstance(value, Path):
        return str(value.resolve())
    if isinstance(value, tuple):
        return [_option_json(v) for v in value]
    return value


def stored_options(opts: dict) -> dict:
    """The options ``--resume`` compares with (all but those free to change, and --force)."""
    return {
        name: _option_json(value)
        for name, value in opts.items()
        if name not in RESUME_FREE and name != "force"
    }


def check_resume_options(ctx: click.Context, opts: dict, checkpoint) -> None:
    """Refuse options given with ``--resume`` that contradict the run's own.

    Raises:
        ConfigError: ``--force``, another ``--out``, or an option whose value differs from the
            one the interrupted run was started with.
    """
    from kinid.errors import ConfigError

    flags = {p.name: p.opts[-1] for p in ctx.command.params if p.name}
    if given(ctx, "force") is not None:
        raise ConfigError(
            f"--resume {checkpoint.directory} continues the run; --force (start over) cannot be "
            "combined with it"
        )
    if opts["out"] is not None and Path(opts["out"]).resolve() != checkpoint.directory.resolve():
        raise ConfigError(
            f"--out {opts['out']} contradicts --resume {checkpoint.directory}: the run writes "
            "into its own directory"
        )
    stored = checkpoint.inputs.get("options", {})
    for name, value in opts.items():
        if name in (*RESUME_FREE, "force", "out") or given(ctx, name) is None:
            continue
        mine = json.loads(json.dumps(_option_json(value)))
        if name in stored and mine != stored[name]:
            shown = stored[name] if stored[name] not in (None, [], False) else "not given"
            raise ConfigError(
                f"{flags.get(name, name)} {_shown(value)} contradicts the interrupted run in "
                f"{checkpoint.directory} (started with {shown}); --resume takes the run's "
                "options, drop it"
            )


def _shown(value) -> str:
    if isinstance(value, tuple):
        return " ".join(str(v) for v in value) or "(none)"
    return str(value)
