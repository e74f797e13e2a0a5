"""``python -m kinid`` runs the command line."""

from kinid.cli import cli

cli(prog_name="kinid")
