"""``python -m kinid`` runs the command line."""

from kinid.cli.main import cli

cli(prog_name="kinid")
