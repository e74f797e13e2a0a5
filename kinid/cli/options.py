"""Option values of the commands turned into kinid values: ``--map`` pairs, the identify config.

Shared by ``kinid identify`` and ``kinid compare``.
"""

from __future__ import annotations

import click

__all__ = ["parse_map", "identify_config", "check_plugins"]


def parse_map(items: tuple[str, ...]) -> dict[str, str]:
    """The ``--map DATA_NAME=MODEL_NAME`` values (repeatable, comma-separated) as a dict.

    Raises:
        click.BadParameter: An item is not ``DATA_NAME=MODEL_NAME``.
    """
    mapping: dict[str, str] = {}
    for item in items:
        for part in item.split(","):
            source, sep, target = part.partition("=")
            if not sep or not source.strip() or not target.strip():
                raise click.BadParameter(
                    f"expected DATA_NAME=MODEL_NAME, got {part!r}", param_hint="--map"
                )
            mapping[source.strip()] = target.strip()
    return mapping


_CONFIG_OPTIONS = (
    "reg",
    "encoder",
    "reg_weight",
    "val_fraction",
    "seed",
    "device",
    "init",
    "refine",
    "robust",
    "explore",
    "refine_iterations",
    "warmup_epochs",
    "refit_epochs",
    "refine_frames",
    "reading_scale",
    "time_offset",
    "epochs",
    "plateau_patience",
    "time_budget",
    "batch_size",
    "lr",
    "geometry_lr",
)
"""Options of ``identify`` that are configuration fields under their own names."""


def identify_config(opts: dict):
    """The :class:`kinid.identify.config.IdentifyConfig` of the ``identify`` command's options."""
    import math

    from kinid.identify.config import IdentifyConfig
    from kinid.options import parse_key_values

    return IdentifyConfig.from_options(
        {
            **{name: opts[name] for name in _CONFIG_OPTIONS},
            "learn": opts["learn"] or None,
            "encoder_options": parse_key_values(opts["encoder_options"], "--encoder-option"),
            "reg_options": parse_key_values(opts["reg_options"], "--reg-option"),
            "pos_scale": opts["pos_scale_mm"] * 1e-3,
            "rot_scale": math.radians(opts["rot_scale_deg"]),
        }
    )


def check_plugins(config) -> None:
    """Fail on unknown plugin names or options before any data is read."""
    from kinid.plugins.manager import encoders, regularizers

    reg_cls = regularizers().get(config.reg, context="--reg")
    encoders().get(config.encoder, context="--encoder")
    reg_cls(config.reg_weight, **config.reg_options)
