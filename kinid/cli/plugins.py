"""``kinid plugins``: list the installed plugins and what each registers."""

from __future__ import annotations

import json

import click

from kinid.errors import PluginsUnavailableError
from kinid.plugins.listing import PluginEntry, PluginListing, plugin_listing

__all__ = ["plugins"]

_NO_DESCRIPTION = "(no description)"


def _entry_lines(entry: PluginEntry) -> list[str]:
    if entry.builtin:
        origin = "built-in"
    else:
        origin = (
            "third-party" if entry.distribution is None else f"distribution {entry.distribution}"
        )
    lines = [f"{entry.name} {entry.version or '?'} ({origin})"]
    if entry.summary:
        lines.append(f"  {entry.summary}")
    lines.append(f"  hooks: {', '.join(entry.hooks) or '(none)'}")
    names = []
    for item in entry.provides:
        word = "alias" if len(item.aliases) == 1 else "aliases"
        alias = f" ({word} {', '.join(item.aliases)})" if item.aliases else ""
        names.append(f"{item.label} {item.name}{alias}")
    width = max((len(name) for name in names), default=0)
    for name, item in zip(names, entry.provides, strict=True):
        lines.append(f"  {name:<{width}}  {item.description or _NO_DESCRIPTION}")
    return lines


def format_listing(listing: PluginListing, show_all: bool) -> str:
    """The text ``kinid plugins`` prints for ``listing``."""
    blocks = ["\n".join(_entry_lines(entry)) for entry in listing.plugins]
    if not listing.plugins:
        hint = "" if show_all else " (use --all to include built-ins)"
        blocks.append(f"no third-party plugins installed{hint}")
    if listing.failures:
        failed = ["failed to load:", *(f"  {f.message}" for f in listing.failures)]
        if listing.disable is not None:
            broken = sum(f.plugin is not None for f in listing.failures)
            failed.append(PluginsUnavailableError.skip_line(listing.disable, broken))
        blocks.append("\n".join(failed))
    return "\n\n".join(blocks)


@click.command()
@click.option("--all", "show_all", is_flag=True, help="Include kinid's built-in plugins.")
@click.option("--json", "as_json", is_flag=True, help="Print the same data as JSON.")
def plugins(show_all: bool, as_json: bool) -> None:
    """List installed plugins, what each registers and plugins that failed to load.

    Each plugin shows its version and what it registers by the name you type (joint,
    encoder, regularizer, recording-format, model-format, command). A plugin's name is what
    KINID_DISABLE_PLUGINS takes.
    """
    listing = plugin_listing(include_builtin=show_all)
    if as_json:
        click.echo(json.dumps(listing.to_json(), indent=2))
        return
    click.echo(format_listing(listing, show_all))
