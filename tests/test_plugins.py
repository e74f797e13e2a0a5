"""The plugin system: hooks, registries, entry points, environment switches."""

from __future__ import annotations

import inspect
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

import kinid
from kinid import hookspecs
from kinid.errors import PluginError, PluginRegistrationError, UnknownNameError
from kinid.plugins.listing import plugin_listing
from kinid.plugins.manager import (
    BUILTIN_PLUGINS,
    encoders,
    get_plugin_manager,
    joint_types,
    regularizers,
    reset_plugin_manager,
)

from .conftest import PLUGIN_PKG, REPO


class _Encoder(kinid.Encoder):
    name = "throwaway-encoder"

    def forward(self, batch):
        return kinid.Latent(mean=self.context.q_center.expand(len(batch), -1))


class _Regularizer(kinid.Regularizer):
    name = "throwaway-reg"


class _Plugin:
    @kinid.hookimpl
    def register_encoders(self, register):
        register(_Encoder)

    @kinid.hookimpl
    def register_regularizers(self, register):
        register(_Regularizer)


def test_builtin_joint_types_come_from_plugins():
    registry = joint_types()
    assert registry.names() == ["ball", "fixed", "free", "prismatic", "revolute"]
    assert registry.origin("hinge") == "kinid_plugins.revolute"
    assert registry.get("continuous") is registry.get("revolute")
    names = {entry.name for entry in plugin_listing(include_builtin=True).plugins}
    assert set(BUILTIN_PLUGINS) <= names


def test_encoder_and_regularizer_hooks_fill_their_registries(register_plugin):
    register_plugin(_Plugin(), name="throwaway")
    assert encoders().get("throwaway-encoder") is _Encoder
    assert regularizers().get("throwaway-reg") is _Regularizer
    assert regularizers().origin("throwaway-reg") == "throwaway"


def test_unknown_name_lists_available(register_plugin):
    register_plugin(_Plugin(), name="throwaway")
    with pytest.raises(UnknownNameError) as info:
        regularizers().get("vae2")
    assert str(info.value) == (
        "unknown regularizer 'vae2'; available: ae, ica, smooth, throwaway-reg, vae"
    )
    assert info.value.available == ["ae", "ica", "smooth", "throwaway-reg", "vae"]


@pytest.mark.parametrize(
    "hook, build, kind, base",
    [
        ("register_encoders", encoders, "encoder", "Encoder"),
        ("register_regularizers", regularizers, "regularizer", "Regularizer"),
    ],
)
def test_registry_rejects_a_class_of_the_wrong_base(register_plugin, hook, build, kind, base):
    class Plain:  # has the name but not the base class
        name = "not-a-subclass"

    class Bad:
        pass

    def register_plain(register):
        register(Plain)

    setattr(Bad, hook, staticmethod(kinid.hookimpl(register_plain)))
    with pytest.raises(
        PluginRegistrationError,
        match=f"^plugin 'wrong-base': {kind} 'not-a-subclass' \\(.*Plain\\) is not a subclass "
        f"of kinid.{base}$",
    ):
        register_plugin(Bad(), name="wrong-base")
    assert "not-a-subclass" not in build()


def test_duplicate_names_are_rejected(register_plugin):
    revolute = joint_types().get("revolute")

    class Again:
        @kinid.hookimpl
        def register_joint_types(self, register):
            register(revolute)

    with pytest.raises(
        PluginRegistrationError,
        match="^plugin 'again': joint type 'revolute' is already registered by built-in plugin "
        "kinid_plugins.revolute",
    ):
        register_plugin(Again(), name="again")
    assert joint_types().origin("revolute") == "kinid_plugins.revolute"


def test_registering_a_non_joint_type_fails(register_plugin):
    class Bad:
        @kinid.hookimpl
        def register_joint_types(self, register):
            class NotAJoint:
                type_name = "nope"

            register(NotAJoint)

    with pytest.raises(PluginError, match="^plugin 'bad': joint type 'nope' .* is not a subclass"):
        register_plugin(Bad(), name="bad")


def _fake_distribution(root: Path, name: str, module_source: str) -> None:
    """An installed-looking distribution (dist-info with an entry point) under ``root``."""
    (root / f"{name}.py").write_text(textwrap.dedent(module_source))
    info = root / f"{name}-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.2.3\n")
    (info / "entry_points.txt").write_text(f"[kinid]\n{name} = {name}\n")


@pytest.fixture
def fresh_manager(monkeypatch, tmp_path):
    """A plugin manager rebuilt from scratch, with ``tmp_path`` importable; restored afterwards."""
    monkeypatch.syspath_prepend(str(tmp_path))
    reset_plugin_manager()
    yield tmp_path
    reset_plugin_manager()


GOOD = """
import kinid

class Enc(kinid.Encoder):
    name = "fake-encoder"

    def forward(self, batch):
        return kinid.Latent(mean=self.context.q_center.expand(len(batch), -1))

@kinid.hookimpl
def register_encoders(register):
    register(Enc)
"""


def test_entry_point_plugins_load_and_can_be_filtered(fresh_manager, monkeypatch):
    _fake_distribution(fresh_manager, "kinid_fake", GOOD)
    assert "fake-encoder" in encoders()
    info = {entry.name: entry for entry in plugin_listing().plugins}["kinid_fake"]
    assert info.version == "1.2.3" and info.hooks == ("register_encoders",) and not info.builtin
    assert info.distribution == "kinid_fake"

    monkeypatch.setenv("KINID_LOAD_PLUGINS", "")
    reset_plugin_manager()
    assert "fake-encoder" not in encoders()
    assert "revolute" in joint_types()  # built-ins are not third-party plugins

    monkeypatch.setenv("KINID_LOAD_PLUGINS", "kinid_fake")
    reset_plugin_manager()
    assert "fake-encoder" in encoders()

    monkeypatch.delenv("KINID_LOAD_PLUGINS")
    monkeypatch.setenv("KINID_DISABLE_PLUGINS", "kinid_fake,kinid_plugins.ball")
    reset_plugin_manager()
    assert "fake-encoder" not in encoders()
    assert "ball" not in joint_types() and "revolute" in joint_types()


def test_misspelled_hook_is_caught(fresh_manager):
    _fake_distribution(
        fresh_manager,
        "kinid_typo",
        """
        import kinid

        @kinid.hookimpl
        def register_joint_typez(register):
            pass
        """,
    )
    with pytest.raises(PluginError, match="'register_joint_typez', which does not exist"):
        get_plugin_manager()


def test_broken_plugin_import_names_the_plugin(fresh_manager):
    _fake_distribution(fresh_manager, "kinid_broken", "raise RuntimeError('boom')\n")
    with pytest.raises(
        PluginError,
        match=r"^plugin 'kinid_broken' \(distribution kinid_broken 1.2.3\): failed to import "
        "'kinid_broken': RuntimeError: boom\nto skip it, set KINID_DISABLE_PLUGINS=kinid_broken$",
    ):
        get_plugin_manager()


@pytest.fixture(scope="module")
def installed_plugin(tmp_path_factory):
    """tests/plugin_pkg pip-installed into a target dir, once per module.

    Returns:
        The environment (``PYTHONPATH`` = the target dir, no plugin filters) for a fresh
        interpreter that sees the package through its entry point.
    """
    root = tmp_path_factory.mktemp("plugin_install")
    target = root / "site"
    source = root / "plugin_pkg"  # build from a copy: a build writes metadata into the source
    shutil.copytree(PLUGIN_PKG, source, ignore=shutil.ignore_patterns("*.egg-info", "build"))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--target",
            str(target),
            str(source),
        ],
        check=True,
        capture_output=True,
        cwd=root,
    )
    env = {**os.environ, "PYTHONPATH": str(target), "OMP_NUM_THREADS": "1"}  # tiny runs
    env.pop("KINID_LOAD_PLUGINS", None)
    env.pop("KINID_DISABLE_PLUGINS", None)
    return env


def _kinid(args, env, cwd):
    """Run ``python -m kinid ARGS`` in a fresh interpreter."""
    return subprocess.run(
        [sys.executable, "-m", "kinid", *args], capture_output=True, text=True, env=env, cwd=cwd
    )


@pytest.mark.slow  # pip install, fresh interpreters
def test_out_of_tree_package_installs_and_registers_through_its_entry_point(
    installed_plugin, tmp_path
):
    """pip-installs tests/plugin_pkg into a target dir and uses it from a fresh interpreter."""
    env = installed_plugin
    model = tmp_path / "screw.xml"
    model.write_text(
        """<mujoco model="screwdriver">
          <compiler angle="radian"/>
          <worldbody>
            <body name="handle">
              <body name="bit" pos="0 0 0.1">
                <joint name="turn" type="screw" axis="0 0 1" pitch="0.002"/>
              </body>
            </body>
          </worldbody>
        </mujoco>"""
    )
    listing = _kinid(["plugins"], env, tmp_path)
    assert listing.returncode == 0, listing.stderr
    assert "screw" in listing.stdout and "0.3.1" in listing.stdout
    assert "register_joint_types" in listing.stdout
    assert "register_regularizers" in listing.stdout
    lines = [" ".join(line.split()) for line in listing.stdout.splitlines()]
    assert "screw 0.3.1 (distribution kinid-screw-joint)" in lines
    assert "joint screw (alias helical) (no description)" in lines
    assert any(line.startswith("regularizer l2q AE + mean_f") for line in lines)
    shown = _kinid(["show", str(model)], env, tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert "turn: screw" in shown.stdout
    blocked = _kinid(["show", str(model)], {**env, "KINID_DISABLE_PLUGINS": "screw"}, tmp_path)
    assert blocked.returncode != 0
    assert "unknown joint type 'screw'" in blocked.stderr and "Traceback" not in blocked.stderr


@pytest.mark.slow  # pip install, fresh interpreters
def test_out_of_tree_regularizer_drives_identify(installed_plugin, tmp_path):
    """``--reg l2q`` from the installed package trains; an unknown ``--reg`` lists it."""
    from click.testing import CliRunner

    from kinid.cli.main import cli

    robot = REPO / "models" / "knee_1dof.urdf"
    simulated = CliRunner().invoke(
        cli, ["simulate", "--robot", str(robot), "--out", str(tmp_path / "sim"), "--frames", "300"]
    )
    assert simulated.exit_code == 0, simulated.output
    data = tmp_path / "sim" / "data.npz"
    common = ["identify", "--robot", str(robot), "--data", str(data), "--epochs", "2", "--quiet"]
    out = tmp_path / "run"
    ran = _kinid([*common, "--reg", "l2q", "--out", str(out)], installed_plugin, tmp_path)
    assert ran.returncode == 0, ran.stderr
    assert ran.stdout == ""
    report = json.loads((out / "report.json").read_text())
    assert report["config"]["reg"] == "l2q"
    assert report["training"]["epochs"] == 2

    missing = tmp_path / "missing"
    unknown = _kinid(
        [*common, "--reg", "nonexistent", "--out", str(missing)], installed_plugin, tmp_path
    )
    assert unknown.returncode != 0
    assert "Traceback" not in unknown.stderr
    expected = "unknown regularizer 'nonexistent'; available: ae, ica, l2q, smooth, vae"
    assert expected in unknown.stderr
    assert not missing.exists()


def test_l2q_penalty_is_the_spread_of_the_measured_frames(screw_plugin):
    reg_cls = regularizers().get("l2q")
    assert reg_cls is screw_plugin.L2QRegularizer
    assert regularizers().origin("l2q") == "screw"
    reg = reg_cls()
    assert reg.weight == reg_cls.default_weight > 0
    q = torch.tensor([[0.0, 1.0], [2.0, 1.0], [100.0, -50.0]], dtype=torch.float64)
    mask = torch.tensor([[True, True], [False, True], [False, False]])  # frame 2 unmeasured
    context = kinid.RegularizerContext(mask=mask)
    penalty = reg.penalty(kinid.Latent(mean=q), context)
    assert float(penalty) == pytest.approx(1.0)  # mean (1, 1): deviations ±1 in column 0
    total, parts = reg.loss(torch.zeros(3, 2, 12, dtype=torch.float64), kinid.Latent(q), context)
    assert parts == {"reconstruction": 0.0, "penalty": pytest.approx(1.0)}
    assert float(total) == pytest.approx(reg_cls.default_weight)


def test_every_hook_is_documented_and_tested():
    specs = [
        name
        for name, fn in inspect.getmembers(hookspecs, inspect.isfunction)
        if hasattr(fn, f"{hookspecs.PROJECT_NAME}_spec")
    ]
    assert set(specs) >= {
        "register_joint_types",
        "register_encoders",
        "register_regularizers",
        "register_recording_formats",
        "register_model_formats",
        "register_commands",
    }
    tests_text = "".join(p.read_text() for p in (REPO / "tests").rglob("*.py"))
    for name in specs:
        assert inspect.getdoc(getattr(hookspecs, name)), f"hook {name} has no docstring"
        assert f"def {name}(" in tests_text, f"hook {name} is not exercised by a test plugin"
