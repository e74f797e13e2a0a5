"""The plugin guide's examples work as written, and every hook is documented and tested.

Each example is the ``python`` block after a ``<!-- readme-example: NAME -->`` line of a page of
the documentation site (``docs/**/*.md``; the plugin author's guide is ``docs/plugins/``). It is
executed as a module, registered as a throwaway plugin, and used the way a user would.
"""

from __future__ import annotations

import re
import types

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import kinid
from kinid import hookspecs
from kinid.cli.main import cli
from kinid.identify.config import IdentifyConfig
from kinid.identify.learning.training import TrainSettings
from kinid.plugins.manager import encoders, joint_types, recording_formats, regularizers
from kinid.tools.simulate import perturb

from .conftest import REPO

PAGES = {
    path.relative_to(REPO).as_posix(): path.read_text()
    for path in sorted((REPO / "docs").rglob("*.md"))
}
HOOK_TABLE = PAGES["docs/plugins/index.md"]  # the plugin author's guide's first page
EXAMPLE = re.compile(r"<!-- readme-example: ([\w-]+) -->\n```python\n(.*?)```", re.S)
FOUND = [(name, page, code) for page, text in PAGES.items() for name, code in EXAMPLE.findall(text)]
EXAMPLES = {name: code for name, _, code in FOUND}
EXAMPLE_PAGES = {name: page for name, page, _ in FOUND}

PIN_URDF = """<robot name="pinned">
  <link name="base"/>
  <link name="arm"/>
  <joint name="pin" type="pin">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0.1 0 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def _example(name: str) -> types.ModuleType:
    module = types.ModuleType(f"readme_example_{name.replace('-', '_')}")
    code = compile(EXAMPLES[name], f"{EXAMPLE_PAGES[name]} example {name!r}", "exec")
    exec(code, module.__dict__)
    return module


def test_the_plugin_docs_have_the_four_examples():
    assert set(EXAMPLES) == {"joint", "encoder", "regularizer", "recording-format"}
    assert len(FOUND) == len(EXAMPLES), "an example name is used twice"
    assert EXAMPLE_PAGES == {
        "joint": "docs/plugins/joint-types.md",
        "encoder": "docs/plugins/encoders.md",
        "regularizer": "docs/plugins/regularizers.md",
        "recording-format": "docs/plugins/recording-formats.md",
    }


@pytest.fixture
def pin(register_plugin, tmp_path):
    register_plugin(_example("joint"), name="readme-pin")
    path = tmp_path / "pinned.urdf"
    path.write_text(PIN_URDF)
    return path


def test_the_joint_example_loads_moves_and_exports(pin, tmp_path):
    assert joint_types().get("pin").description
    model = kinid.load_robot(pin)
    assert model.joint_ranges().tolist() == [[-1.5, 1.5]]
    with torch.no_grad():
        model.joint("pin").point.copy_(torch.tensor([0.0, 0.02, 0.0], dtype=torch.float64))
    q = torch.tensor([[0.0], [0.7]], dtype=torch.float64)
    arm = model(q, frames=["arm"])["arm"]
    # a rotation about z through (0.1, 0.02, 0) in the base frame (the joint's frame is at x=0.1)
    turn = arm[1, :3, :3]
    assert torch.allclose(turn[2], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
    centre = torch.tensor([0.1, 0.02, 0.0], dtype=torch.float64)
    assert torch.allclose(arm[1, :3, :3] @ (arm[0, :3, 3] - centre) + centre, arm[1, :3, 3])
    for suffix in (".urdf", ".xml"):  # written as plain hinges, which reload to the same FK
        out = tmp_path / f"out{suffix}"
        kinid.write_model(model, out)
        again = kinid.load_robot(out)(q, frames=["arm"])["arm"]
        assert torch.allclose(again, arm, atol=1e-12)


def test_simulate_moves_the_example_joints_point(pin):
    model = kinid.load_robot(pin)
    moved = perturb(model, degrees=5.0, mm=3.0, seed=1)
    before, after = model.joint("pin").lines()[0], moved.joint("pin").lines()[0]
    assert np.array_equal(after.axis, before.axis)
    assert 0.5e-3 < np.linalg.norm(after.point - before.point) <= 3e-3 + 1e-12


def _knee_run(config: IdentifyConfig):
    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, _, _ = kinid.simulate(model, 300, noise_mm=0.2, noise_deg=0.1, seed=2)
    return kinid.identify(model, recording, config)


def test_the_encoder_example_trains(register_plugin):
    register_plugin(_example("encoder"), name="readme-linear")
    assert "linear" in encoders()
    config = IdentifyConfig(
        encoder="linear",
        encoder_options={"scale": "0.001"},
        refine=False,
        warmup_epochs=2,
        train=TrainSettings(epochs=3, batch_size=64),
    )
    run = _knee_run(config)
    assert np.isfinite(run.report["metrics"]["val_mse"])
    assert run.encoder.options == {"scale": 0.001}
    with pytest.raises(kinid.ConfigError, match="unknown option 'bogus'"):
        _knee_run(IdentifyConfig(encoder="linear", encoder_options={"bogus": "1"}, refine=False))


def test_the_regularizer_example_pulls_the_mean(register_plugin):
    register_plugin(_example("regularizer"), name="readme-centred")
    cls = regularizers().get("centred")
    reg = cls(None, centre="0.5")
    assert reg.weight == 0.1 and reg.options == {"centre": 0.5}
    mean = torch.tensor([[0.2], [0.4]], dtype=torch.float64, requires_grad=True)
    context = kinid.RegularizerContext(mask=torch.ones(2, 1, dtype=torch.bool))
    penalty = reg.penalty(kinid.Latent(mean), context)
    assert penalty.item() == pytest.approx((0.3 - 0.5) ** 2)
    penalty.backward()
    assert mean.grad[:, 0].tolist() == pytest.approx([-0.2, -0.2])
    with pytest.raises(kinid.ConfigError, match="unknown option 'center'"):
        cls(None, center="1")


def test_the_recording_format_example_round_trips(register_plugin, tmp_path):
    register_plugin(_example("recording-format"), name="readme-pose-lines")
    assert "pose-lines" in recording_formats()
    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, _, _ = kinid.simulate(model, 50, seed=4, dropout=0.1)
    path = tmp_path / "take.poses.txt"
    kinid.write_recording(recording, path)
    again = kinid.read_recording(path)
    assert set(again.poses) == set(recording.poses)
    seen = {b: ~np.isnan(p).any(axis=(1, 2)) for b, p in recording.poses.items()}
    kept = np.logical_or.reduce(list(seen.values()))  # a frame with no body has no line
    assert np.array_equal(again.time, recording.time[kept])
    for body, poses in recording.poses.items():
        assert np.array_equal(~np.isnan(again.poses[body]).any(axis=(1, 2)), seen[body][kept])
        assert np.allclose(again.poses[body][seen[body][kept]], poses[seen[body]], atol=1e-12)
    shown = CliRunner().invoke(cli, ["data", str(path), "--json"])
    assert shown.exit_code == 0, shown.output
    bad = tmp_path / "bad.poses.txt"
    bad.write_text("0.0 femur 1 2 3\n")
    with pytest.raises(kinid.DataError, match="line 1: expected 9 fields"):
        kinid.read_recording(bad)


def test_every_hook_is_documented_in_the_plugin_docs_and_used_in_the_tests():
    hooks = [name for name in dir(hookspecs) if name.startswith("register_")]
    assert len(hooks) == 6
    tests = "\n".join(path.read_text() for path in (REPO / "tests").rglob("*.py"))
    for hook in hooks:
        assert f"`{hook}(" in HOOK_TABLE, f"{hook} is not in the plugin guide's hook table"
        assert f"def {hook}(" in tests or f"{hook}=" in tests, f"no test implements {hook}"
