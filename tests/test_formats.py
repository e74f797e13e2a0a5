"""File formats as plugins: built-ins through the hooks, an installed third-party package, blocking.

The recording and model formats are registered through ``register_recording_formats`` and
``register_model_formats`` by the built-in plugins ``kinid_plugins.recording_formats`` and
``kinid_plugins.model_formats``, and by ``tests/format_plugin_pkg`` (``.poses.json`` recordings,
``.chain.json`` models), which is pip-installed into a target directory here.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import DataError, ModelFileError, UnknownNameError
from kinid.model.load import load_robot, model_format_for, write_model
from kinid.plugins.manager import model_formats, recording_formats, reset_plugin_manager
from kinid.recording.format import RecordingFormat
from kinid.recording.io import read_recording, resolve_recording_format, write_recording
from kinid.recording.recording import Recording
from kinid.recording.units import UNIT_ALIASES, UNIT_SCALES, resolve_unit

from .conftest import REPO

FORMAT_PKG = REPO / "tests" / "format_plugin_pkg"
PLUGIN_MODULE = "kinid_json_formats"
KNEE = REPO / "models" / "knee_1dof.urdf"


def _rigid(frames: int) -> np.ndarray:
    poses = np.tile(np.eye(4), (frames, 1, 1))
    poses[:, :3, 3] = np.arange(3 * frames, dtype=float).reshape(frames, 3) * 1e-2
    return poses


@pytest.fixture
def fresh_plugins(monkeypatch):
    """Plugins reloaded from scratch for one test (with its environment), and again after it."""
    reset_plugin_manager()
    yield monkeypatch
    monkeypatch.undo()
    reset_plugin_manager()


# --- the built-in formats are plugins ----------------------------------------------------------


def test_builtin_formats_come_from_their_plugins():
    formats = recording_formats()
    assert set(formats.names()) == {
        *("npz", "npy", "csv", "motive", "testbench", "c3d", "c3d-markers", "trc", "rosbag")
    }
    assert {formats.origin(name) for name in formats.names()} == {"kinid_plugins.recording_formats"}
    assert {n for n in formats.names() if formats.get(n).can_write()} == {"npz", "csv", "trc"}
    models = model_formats()
    assert models.names() == ["mjcf", "urdf", "xacro"]
    assert {models.origin(name) for name in models.names()} == {"kinid_plugins.model_formats"}
    assert model_format_for("a.xml").name == model_format_for("b.MJCF").name == "mjcf"


def test_blocking_the_recording_formats_plugin_makes_npz_unknown(fresh_plugins, tmp_path):
    path = tmp_path / "take.npz"
    write_recording(Recording.from_arrays({"a": _rigid(3)}), path)
    fresh_plugins.setenv("KINID_DISABLE_PLUGINS", "kinid_plugins.recording_formats")
    reset_plugin_manager()
    assert len(recording_formats()) == 0
    with pytest.raises(DataError, match=r"unknown recording format .*available.*: none") as info:
        read_recording(path)
    assert "\n" not in str(info.value)
    result = CliRunner().invoke(cli, ["data", str(path)])
    assert result.exit_code != 0
    assert "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert "unknown recording format" in result.output


def test_blocking_the_model_formats_plugin_blocks_loading_and_export(fresh_plugins, tmp_path):
    model = load_robot(KNEE)
    fresh_plugins.setenv("KINID_DISABLE_PLUGINS", "kinid_plugins.model_formats")
    reset_plugin_manager()
    with pytest.raises(ModelFileError, match=r"unknown model file extension '\.urdf'"):
        load_robot(KNEE)
    with pytest.raises(UnknownNameError, match=r"unknown model format 'urdf'"):
        model.to_urdf(tmp_path / "out.urdf")  # the writers go through the registry too
    assert not (tmp_path / "out.urdf").exists()


class _Gz(RecordingFormat):
    name = "gz-test"
    suffixes = (".gz",)
    description = "test: any .gz"

    def read(self, path, *, allow_pickle, units):
        return Recording.from_arrays({"gz": _rigid(2)}, source=path)


class _RecGz(_Gz):
    name = "rec-gz-test"
    suffixes = (".rec.gz",)

    def read(self, path, *, allow_pickle, units):
        return Recording.from_arrays({"rec": _rigid(2)}, source=path)


class _SuffixPlugin:
    @kinid.hookimpl
    def register_recording_formats(self, register):
        register(_Gz)
        register(_RecGz)


def test_the_longest_matching_suffix_wins(register_plugin, tmp_path):
    register_plugin(_SuffixPlugin(), name="suffix-test")
    for name, expected in (("take.rec.gz", "rec-gz-test"), ("take.gz", "gz-test")):
        path = tmp_path / name
        path.write_text("x")
        assert resolve_recording_format(path).name == expected
        assert read_recording(path).meta["format"] == expected
    with pytest.raises(DataError, match="unknown writable recording format 'gz-test'"):
        write_recording(
            Recording.from_arrays({"a": _rigid(2)}), tmp_path / "o.gz", format="gz-test"
        )


def test_one_table_of_length_units():
    assert set(UNIT_ALIASES.values()) == set(UNIT_SCALES)
    for spelled, unit in (("Millimeters", "mm"), ("metres", "m"), (" CM ", "cm"), ("mm", "mm")):
        assert resolve_unit(None, spelled, "POINT:UNITS", None) == unit
    assert resolve_unit("cm", "Millimeters", "POINT:UNITS", None) == "cm"
    with pytest.raises(
        DataError, match=r"unsupported 'Length Units' 'Inches'; valid: Meters \(m\)"
    ):
        resolve_unit(None, "Inches", "'Length Units'", None, shown=("Meters",))


# --- an installed third-party format package ---------------------------------------------------


@pytest.fixture(scope="module")
def installed_formats(tmp_path_factory):
    """tests/format_plugin_pkg pip-installed into a target directory; removed afterwards."""
    root = tmp_path_factory.mktemp("format_plugin")
    target = root / "site"
    source = root / "format_plugin_pkg"  # build from a copy: a build writes into the source
    shutil.copytree(FORMAT_PKG, source, ignore=shutil.ignore_patterns("*.egg-info", "build"))
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation"]
        + ["--no-index", "--target", str(target), str(source)],
        check=True,
        capture_output=True,
        cwd=root,
    )
    yield target
    shutil.rmtree(target)  # uninstall


@contextlib.contextmanager
def _on_path(target: Path):
    """The installed package importable (so its entry point is found), and forgotten after."""
    sys.path.insert(0, str(target))
    importlib.invalidate_caches()
    reset_plugin_manager()
    try:
        yield
    finally:
        sys.path.remove(str(target))
        sys.modules.pop(PLUGIN_MODULE, None)
        importlib.invalidate_caches()
        reset_plugin_manager()


@pytest.fixture
def format_plugin(installed_formats, monkeypatch):
    """The installed format package loaded through its ``kinid`` entry point for one test."""
    monkeypatch.delenv("KINID_LOAD_PLUGINS", raising=False)
    monkeypatch.delenv("KINID_DISABLE_PLUGINS", raising=False)
    with _on_path(installed_formats):
        yield installed_formats


def _poses_json(path: Path) -> Path:
    rows = [[10.0, 20.0, 30.0, 1.0, 0.0, 0.0, 0.0], None, [11.0, 20.0, 30.0, 0.0, 0.0, 0.0, 1.0]]
    hand = {"bodies": {"hand": rows, "base": [[0, 0, 0, 1, 0, 0, 0]] * 3}}
    path.write_text(json.dumps({"units": "mm", "time": [0.0, 0.01, 0.02], **hand}))
    return path


@pytest.mark.slow  # pip install
def test_an_installed_recording_format_reads_and_writes(format_plugin, tmp_path):
    assert recording_formats().origin("poses-json") == "json_formats"
    path = _poses_json(tmp_path / "take.poses.json")
    recording = kinid.read_recording(path)
    assert recording.meta["format"] == "poses-json" and recording.units == "mm"
    assert recording.bodies == ["hand", "base"]
    np.testing.assert_allclose(recording.poses["hand"][0, :3, 3], [0.01, 0.02, 0.03])
    assert np.isnan(recording.poses["hand"][1]).all()
    np.testing.assert_allclose(recording.poses["hand"][2, :3, :3], np.diag([-1.0, -1.0, 1.0]))
    copy = tmp_path / "copy.poses.json"
    kinid.write_recording(recording, copy)
    again = kinid.read_recording(copy)
    for body in recording.bodies:
        np.testing.assert_allclose(again.poses[body], recording.poses[body], atol=1e-15)
    described = CliRunner().invoke(cli, ["data", str(path), "--json"])
    assert described.exit_code == 0, described.output
    info = json.loads(described.output)
    assert info["format"] == "poses-json" and info["frames"] == 3


@pytest.mark.slow  # pip install
def test_an_installed_model_format_loads_converts_and_exports(format_plugin, tmp_path):
    assert model_formats().origin("chain-json") == "json_formats"
    chain = tmp_path / "knee.chain.json"
    converted = CliRunner().invoke(cli, ["convert", str(KNEE), str(chain)])
    assert converted.exit_code == 0, converted.output
    model, original = load_robot(chain), load_robot(KNEE)
    assert model.joint_names == original.joint_names
    q = torch.tensor([[0.3], [-0.7]], dtype=torch.float64)
    for name in original.frame_names:
        torch.testing.assert_close(model.forward(q)[name], original.forward(q)[name])
    back = tmp_path / "back.urdf"
    write_model(model, back)
    assert load_robot(back).joint_names == original.joint_names
    shown = CliRunner().invoke(cli, ["show", str(chain)])
    assert shown.exit_code == 0 and "revolute" in shown.output


@pytest.mark.slow  # pip install
def test_uninstalling_the_package_removes_its_formats(installed_formats, tmp_path):
    path = _poses_json(tmp_path / "take.poses.json")
    with _on_path(installed_formats):
        assert read_recording(path).meta["format"] == "poses-json"
    assert "poses-json" not in recording_formats() and "chain-json" not in model_formats()
    with pytest.raises(DataError, match="cannot tell the recording format"):
        read_recording(path)


@pytest.mark.slow
def test_a_fresh_interpreter_lists_and_uses_the_installed_formats(installed_formats, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(installed_formats), "OMP_NUM_THREADS": "1"}
    env.pop("KINID_LOAD_PLUGINS", None)
    env.pop("KINID_DISABLE_PLUGINS", None)
    path = _poses_json(tmp_path / "take.poses.json")

    def kinid_cli(*args, **extra):
        return subprocess.run(
            [sys.executable, "-m", "kinid", *args],
            capture_output=True,
            text=True,
            env={**env, **extra},
        )

    listing = kinid_cli("plugins")
    assert listing.returncode == 0, listing.stderr
    assert "json_formats" in listing.stdout and "0.2.0" in listing.stdout
    assert "recording-format poses-json" in listing.stdout
    assert "model-format chain-json" in listing.stdout
    described = kinid_cli("data", str(path))
    assert described.returncode == 0, described.stderr
    assert "poses-json" in described.stdout
    blocked = kinid_cli("data", str(path), KINID_DISABLE_PLUGINS="json_formats")
    assert blocked.returncode != 0 and "Traceback" not in blocked.stderr
    assert "unknown recording format" in blocked.stderr
