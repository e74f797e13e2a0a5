"""``--xacro-arg NAME:=VALUE`` and ``--package NAME=DIR``: the options of a xacro ``--robot``.

:func:`model_file_options` adds both to a command that reads a model file, and runs the command
with them in force (:func:`kinid.model.formats.xacro_reader.xacro_options`, and the environment
variables that a grid's worker processes inherit).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os

import click

__all__ = ["model_file_options", "parse_xacro_args", "parse_packages", "using_model_options"]


def parse_xacro_args(items: tuple[str, ...]) -> dict[str, str]:
    """The ``--xacro-arg NAME:=VALUE`` values (as ``xacro`` takes them) as a dict.

    Raises:
        click.BadParameter: An item is not ``NAME:=VALUE``.
    """
    args: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name.strip():
            raise click.BadParameter(
                f"expected NAME:=VALUE (as xacro takes it), got {item!r}", param_hint="--xacro-arg"
            )
        args[name.strip()] = value
    return args


def parse_packages(items: tuple[str, ...]) -> dict[str, str]:
    """The ``--package NAME=DIR`` values as a dict.

    Raises:
        click.BadParameter: An item is not ``NAME=DIR``.
    """
    packages: dict[str, str] = {}
    for item in items:
        name, sep, folder = item.partition("=")
        if not sep or not name.strip() or not folder.strip():
            raise click.BadParameter(f"expected NAME=DIR, got {item!r}", param_hint="--package")
        packages[name.strip()] = folder.strip()
    return packages


@contextlib.contextmanager
def using_model_options(xacro_args: dict[str, str], packages: dict[str, str]):
    """Within: xacro files expand with these (this process and the processes it starts)."""
    from kinid.model.formats.xacro_reader import ARGS_ENV, PACKAGES_ENV, xacro_options

    if not xacro_args and not packages:
        yield
        return
    saved = {name: os.environ.get(name) for name in (ARGS_ENV, PACKAGES_ENV)}
    os.environ[ARGS_ENV] = json.dumps(xacro_args)
    os.environ[PACKAGES_ENV] = json.dumps(packages)
    try:
        with xacro_options(xacro_args, packages):
            yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


_XACRO_ARG = click.option(
    "--xacro-arg",
    "xacro_args",
    multiple=True,
    metavar="NAME:=VALUE",
    help="Argument of a xacro model (<xacro:arg>), as xacro takes it (repeatable).",
)
_PACKAGE = click.option(
    "--package",
    "packages",
    multiple=True,
    metavar="NAME=DIR",
    help="Folder of ROS package NAME for $(find NAME) and package://NAME/ (repeatable; looked "
    "in before ROS_PACKAGE_PATH, AMENT_PREFIX_PATH and the folders around the model).",
)


def model_file_options(keep: bool = False):
    """Decorator: add ``--xacro-arg`` and ``--package``; run the command with them in force.

    Args:
        keep: Pass the options on to the command (as ``xacro_args`` and ``packages``, tuples of
            the strings given); by default they are taken out.
    """

    def decorate(command):
        @functools.wraps(command)
        def wrapper(*args, **kwargs):
            given = (kwargs["xacro_args"], kwargs["packages"])
            if not keep:
                del kwargs["xacro_args"], kwargs["packages"]
            with using_model_options(parse_xacro_args(given[0]), parse_packages(given[1])):
                return command(*args, **kwargs)

        return _XACRO_ARG(_PACKAGE(wrapper))

    return decorate
