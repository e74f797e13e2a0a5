"""The ``kinid`` command line: version, plugins, show, convert, one-line errors."""

from __future__ import annotations

import re

import click
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli

from .conftest import REPO

CHAIN = """<mujoco model="chain">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base">
      <body name="arm" pos="0 0 0.2">
        <joint name="shoulder" type="hinge" axis="0 1 0" pos="0 0 0.01" range="-1 1"/>
        <joint name="wrist" type="ball"/>
        <site name="tip" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def chain_xml(tmp_path):
    path = tmp_path / "chain.xml"
    path.write_text(CHAIN)
    return path


def test_version():
    result = CliRunner().invoke(cli, ["--version"])
    assert result.exit_code == 0 and kinid.__version__ in result.output


def test_plugins_lists_builtins_only_with_all():
    runner = CliRunner()
    plain = runner.invoke(cli, ["plugins"])
    assert plain.exit_code == 0 and "kinid_plugins.revolute" not in plain.output
    full = runner.invoke(cli, ["plugins", "--all"])
    assert full.exit_code == 0
    assert "kinid_plugins.revolute" in full.output and "register_joint_types" in full.output


def test_show_prints_frames_joints_and_columns(chain_xml):
    result = CliRunner().invoke(cli, ["show", str(chain_xml)])
    assert result.exit_code == 0, result.output
    assert "shoulder: revolute" in result.output
    assert "q columns: shoulder, wrist.rx, wrist.ry, wrist.rz" in result.output
    assert "tip (site)" in result.output


@pytest.mark.parametrize(
    "args, message",
    [
        (["show", "missing.urdf"], "missing.urdf: no such file"),
        (["show", "model.stl"], "unknown model file extension '.stl'"),
    ],
)
def test_bad_input_is_one_line_and_non_zero(tmp_path, args, message):
    result = CliRunner().invoke(cli, args)
    assert result.exit_code != 0
    assert message in result.output
    assert "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_convert_round_trips_and_refuses_to_overwrite(chain_xml, tmp_path):
    runner = CliRunner()
    out = tmp_path / "chain_out.xml"
    first = runner.invoke(cli, ["convert", str(chain_xml), str(out)])
    assert first.exit_code == 0, first.output
    again = runner.invoke(cli, ["convert", str(chain_xml), str(out)])
    assert again.exit_code != 0 and "exists; pass --force" in again.output
    assert runner.invoke(cli, ["convert", str(chain_xml), str(out), "--force"]).exit_code == 0
    bad = runner.invoke(cli, ["convert", str(chain_xml), str(tmp_path / "x.obj")])
    assert bad.exit_code != 0 and "unknown extension '.obj'" in bad.output


def test_convert_floating_base_as_root_link(tmp_path):
    from tests.test_pk_interop import FREE

    source = tmp_path / "free.xml"
    source.write_text(FREE)
    runner = CliRunner()
    out = tmp_path / "free.urdf"
    result = runner.invoke(cli, ["convert", str(source), str(out), "--floating-base", "root"])
    assert result.exit_code == 0, result.output
    assert 'type="floating"' not in out.read_text() and '<link name="torso"' in out.read_text()
    wrong = runner.invoke(
        cli, ["convert", str(source), str(tmp_path / "x.xml"), "--floating-base", "root"]
    )
    assert wrong.exit_code != 0 and "only for a .urdf OUT" in wrong.output
    fixed = runner.invoke(
        cli,
        ["convert", "models/arm_7dof.urdf", str(tmp_path / "y.urdf"), "--floating-base", "root"],
    )
    assert fixed.exit_code != 0 and "exactly one floating body" in fixed.output
    assert "Traceback" not in fixed.output


class _CommandPlugin:
    @kinid.hookimpl
    def register_commands(self, cli):
        @cli.command(name="hello-plugin")
        def hello():
            """Say hello from a plugin."""
            click.echo("hello from a plugin")


def test_plugins_add_commands(register_plugin):
    register_plugin(_CommandPlugin(), name="cmds")
    runner = CliRunner()
    assert "hello-plugin" in runner.invoke(cli, ["--help"]).output
    result = runner.invoke(cli, ["hello-plugin"])
    assert result.exit_code == 0 and "hello from a plugin" in result.output


def test_bundled_hand_model_shows(tmp_path):
    hand = REPO / "models" / "hand.urdf"
    if not hand.exists():
        pytest.skip("models/hand.urdf not written yet")
    result = CliRunner().invoke(cli, ["show", str(hand)])
    assert result.exit_code == 0, result.output
    assert len(result.output.split("q columns: ")[1].split(",")) == 7


BAD_FILES = {
    "malformed.xml": (
        "<mujoco>\n<worldbody>\n<body name='a'>\n</worldbody>\n</mujoco>\n",
        r"malformed\.xml:\d+",
    ),
    "unknown_type.urdf": (
        """<robot name="r"><link name="a"/><link name="b"/>
        <joint name="j" type="hinje"><parent link="a"/><child link="b"/></joint></robot>""",
        r"unknown_type\.urdf.*<joint name='j'>.*unknown joint type 'hinje'; available: .*revolute",
    ),
    "missing_child.urdf": (
        """<robot name="r"><link name="a"/>
        <joint name="j" type="fixed"><parent link="a"/><child link="zz"/></joint></robot>""",
        r"missing_child\.urdf.*joint.*'j'.*zz",
    ),
    "loop.urdf": (
        """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="bc" type="fixed"><parent link="b"/><child link="c"/></joint>
        <joint name="cb" type="fixed"><parent link="c"/><child link="b"/></joint></robot>""",
        r"loop\.urdf.*",
    ),
    "two_roots.urdf": (
        """<robot name="r"><link name="a"/><link name="b"/></robot>""",
        r"two_roots\.urdf.*several root links.*: a, b",
    ),
    "missing_include.xml": (
        """<mujoco><include file="nothere.xml"/><worldbody/></mujoco>""",
        r"missing_include\.xml:1.*<include.*nothere\.xml",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_model_files_fail_with_one_line(tmp_path, name):
    text, pattern = BAD_FILES[name]
    path = tmp_path / name
    path.write_text(text)
    result = CliRunner().invoke(cli, ["show", str(path)])
    assert result.exit_code == 1
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert re.search(pattern, lines[0]), lines[0]
    assert lines[0].startswith("Error: ")


def test_failed_export_leaves_nothing_behind(chain_xml, tmp_path):
    out = tmp_path / "chain.urdf"  # the chain has a ball joint, which URDF cannot express
    result = CliRunner().invoke(cli, ["convert", str(chain_xml), str(out)])
    assert result.exit_code == 1
    assert "URDF has no ball" in result.output and "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chain.xml"]


def test_data_command_describes_a_recording(tmp_path):
    import json

    model = kinid.load_robot(REPO / "models" / "knee_1dof.urdf")
    recording, _, _ = kinid.simulate(model, 100, seed=0)
    recording.poses["tibia"][:10] = float("nan")
    path = tmp_path / "rec.npz"
    kinid.write_recording(recording, path)
    result = CliRunner().invoke(cli, ["data", str(path)])
    assert result.exit_code == 0, result.output
    assert "npz, 100 frames, 2 bodies (femur, tibia), 100 Hz" in result.output
    assert "tibia: 10.0 % missing" in result.output
    info = json.loads(CliRunner().invoke(cli, ["data", str(path), "--json"]).output)
    assert (
        info["bodies"]["tibia"]["missing_fraction"] == pytest.approx(0.1) and info["frames"] == 100
    )
    missing = CliRunner().invoke(cli, ["data", str(tmp_path / "nope.npz")])
    assert missing.exit_code == 1 and len(missing.output.strip().splitlines()) == 1
