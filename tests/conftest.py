"""Shared fixtures: one torch thread, small simulated knees, throwaway plugins, repository paths.

The fast suite (``pytest``) deselects the tests marked ``slow`` (pyproject's ``addopts``);
``pytest -m slow`` runs only those, ``pytest -m ""`` runs everything.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import kinid
from kinid.geometry import np_axis_angle_quat, np_quat_to_matrix
from kinid.plugins.manager import get_plugin_manager
from kinid.recording.recording import Recording
from kinid.tools.simulate import simulate

REPO = Path(__file__).resolve().parents[1]
PLUGIN_PKG = REPO / "tests" / "plugin_pkg"
SHARED_DATA = REPO.parent / "shared" / "data"
KNEE = REPO / "models" / "knee_1dof.urdf"
SHORT_KNEE_FRAMES = 1000


def tilted_knee(degrees: float, shift_m: float = 0.01) -> kinid.KinematicModel:
    """The 1-DOF knee, its axis tilted by ``degrees``, its pivot moved ``shift_m`` (a start)."""
    model = kinid.load_robot(KNEE)
    joint = model.joint("knee_flexion")
    with torch.no_grad():
        axis = joint.axis.numpy()
        normal = np.cross(axis, [1.0, 0.0, 0.0])
        normal /= np.linalg.norm(normal)
        rot = np_quat_to_matrix(np_axis_angle_quat(normal, math.radians(degrees)))
        joint.axis_raw.copy_(torch.tensor(rot @ axis))
        joint.point.add_(torch.tensor([shift_m, 0.0, 0.0]))
    return model


@pytest.fixture(scope="session", autouse=True)
def _one_torch_thread():
    """Run torch on one CPU thread for the whole session.

    The suite's runs are tiny: a second thread saves little on them, and on a busy machine the
    threads spin against each other, several times the CPU time for the same wall time. The
    subprocesses the tests start get ``OMP_NUM_THREADS=1`` for the same reason.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def short_knee() -> tuple[Recording, dict]:
    """The 1-DOF knee simulated for short runs: 1000 frames, 0.5 mm / 0.2° noise (recording, truth).

    Session-scoped: a test must not change the recording in place (``select`` gives a copy).
    """
    recording, truth, _ = simulate(
        kinid.load_robot(KNEE), SHORT_KNEE_FRAMES, noise_mm=0.5, noise_deg=0.2, seed=3
    )
    return recording, truth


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


class StopOnce:
    """A stage that interrupts a checkpointed run (Ctrl-C), but not once it is resumed."""

    name = "stop once"
    rerun_on_resume = False

    def run(self, run):
        if run.checkpoint is not None and not run.checkpoint.resuming:
            raise KeyboardInterrupt
