"""Shared fixtures: throwaway plugin registration, repository paths."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from kinid.plugins.manager import get_plugin_manager

REPO = Path(__file__).resolve().parents[1]
PLUGIN_PKG = REPO / "tests" / "plugin_pkg"
SHARED_DATA = REPO.parent / "shared" / "data"


def import_screw_plugin():
    """Import the test package's plugin module in-process without installing it.

    The package directory is not put on ``sys.path``: metadata left there by a build would make
    ``importlib.metadata`` see it as installed.
    """
    if "kinid_screw" in sys.modules:
        return sys.modules["kinid_screw"]
    spec = importlib.util.spec_from_file_location("kinid_screw", PLUGIN_PKG / "kinid_screw.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["kinid_screw"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def register_plugin():
    """Register plugins for one test; they are unregistered afterwards."""
    pm = get_plugin_manager()
    added = []

    def register(plugin, name=None):
        pm.register(plugin, name=name)
        added.append(plugin)
        return plugin

    yield register
    for plugin in added:
        pm.unregister(plugin)


@pytest.fixture
def screw_plugin(register_plugin):
    """The test package's screw joint type, registered in-process."""
    kinid_screw = import_screw_plugin()
    pm = get_plugin_manager()
    if not pm.is_registered(kinid_screw):
        register_plugin(kinid_screw, name="screw")
    return kinid_screw
