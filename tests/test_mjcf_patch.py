"""MJCF export as an edit of the source: physics survive, only identified quantities change."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from lxml import etree

import kinid
from kinid.errors import ExportError
from kinid.model.consumers import mujoco_fk_error

SIZES = ("nq", "nv", "nu", "nsensor", "ngeom", "ntendon", "neq", "nkey", "nmesh", "nmat", "npair")

MAIN = """<mujoco model="rich">
  <compiler angle="degree" meshdir="assets" autolimits="true"/>
  <option timestep="0.004" gravity="0 0 -9.8"/>
  <default>
    <joint damping="0.1" axis="0 1 0"/>
    <default class="leg"><geom type="capsule" size="0.03" density="800"/></default>
    <default class="ranger"><site type="capsule" size="0.004"/></default>
  </default>
  <asset>
    <mesh name="tet" file="tet.obj"/>
    <material name="red" rgba="1 0 0 1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" material="red"/>
    <site name="world_site" pos="0.1 0.2 0.3"/>
    <body name="torso" pos="0 0 1" euler="10 20 30">
      <joint name="slide" type="slide" axis="1 0 0" range="-0.5 0.5"/>
      <geom name="chest" type="box" size="0.1 0.2 0.3"/>
      <geom type="mesh" mesh="tet"/>
      <site name="torso" pos="0 0 0.2"/>
      <site pos="0.05 0 0"/>
      <frame pos="0.1 0 -0.2" euler="0 0 90">
        <body name="upper" childclass="leg" pos="0 0.05 0" axisangle="1 0 0 20">
          <joint name="hip" pos="0 0 0.02" range="-45 45"/>
          <geom name="thigh" fromto="0 0 0 0 0 -0.3"/>
          <site name="rf" class="ranger" fromto="0 0 0 0.1 0 0"/>
          <body name="lower" pos="0 0 -0.3">
            <joint name="knee" type="ball"/>
            <geom name="shin" fromto="0 0 0 0 0 -0.25"/>
            <body name="welded" pos="0 0 -0.25">
              <inertial pos="0 0 0" mass="0.3" diaginertia="0.001 0.002 0.0025"/>
            </body>
          </body>
        </body>
      </frame>
      <body name="arm" pos="0 0.25 0.2">
        <joint name="a1" axis="0 0 1" range="-90 90"/>
        <joint name="a2" axis="1 0 0" ref="10"/>
        <geom name="hand" type="sphere" size="0.05"/>
      </body>
    </body>
  </worldbody>
  <contact><pair geom1="floor" geom2="hand"/></contact>
  <tendon>
    <fixed name="t"><joint joint="hip" coef="1"/><joint joint="a1" coef="-1"/></fixed>
  </tendon>
  <equality><joint joint1="a2" joint2="a1" polycoef="0 0.5 0 0 0"/></equality>
  <include file="parts/control.xml"/>
  <keyframe><key name="home" qpos="0.1 0.2 1 0 0 0 0.3 0.4"/></keyframe>
</mujoco>
"""

CONTROL = """<mujoco>
  <actuator><motor joint="hip" gear="10"/><position joint="a1" kp="5"/></actuator>
  <sensor><jointpos joint="hip"/><rangefinder site="rf"/><framepos objtype="site" objname="torso"/>
  </sensor>
</mujoco>
"""

TET = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


@pytest.fixture
def rich(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    (src / "assets").mkdir(parents=True)
    (src / "parts").mkdir()
    (src / "assets" / "tet.obj").write_text(TET)
    (src / "parts" / "control.xml").write_text(CONTROL)
    (src / "rich.xml").write_text(MAIN)
    return src / "rich.xml"


def identify_like(model: kinid.KinematicModel, seed: int = 3) -> None:
    rng = np.random.default_rng(seed)
    with torch.no_grad():
        for param in model.parameters():
            param.add_(torch.tensor(rng.uniform(-0.05, 0.05, param.shape), dtype=param.dtype))


def random_q(model: kinid.KinematicModel, n: int = 6) -> torch.Tensor:
    rng = np.random.default_rng(0)
    ranges = model.joint_ranges().numpy()
    lo = np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], -1.0)
    hi = np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], 1.0)
    return torch.tensor(rng.uniform(lo, hi, size=(n, model.n_dof)))


def test_site_named_like_its_body_is_the_frame_site_name(rich: Path) -> None:
    model = kinid.load_robot(rich)
    assert model.frame_kind("torso") == "body" and model.frame_kind("site:torso") == "site"
    assert model.resolve_frame("body:torso") == "torso"
    assert model.resolve_frame("site:torso") == "site:torso"
    assert model.resolve_frame("site:rf") == "rf" and model.resolve_frame("rf") == "rf"
    with pytest.raises(kinid.UnknownNameError, match="site:chest"):
        model.resolve_frame("site:chest")
    assert mujoco_fk_error(rich, model, random_q(model)) <= 1e-12
    poses = model.forward(model.qpos0(), frames=["body:torso", "site:torso"])
    assert set(poses) == {"body:torso", "site:torso"}
    assert not torch.allclose(poses["body:torso"], poses["site:torso"])


def test_identified_export_keeps_the_physics(rich: Path, tmp_path: Path) -> None:
    original = mujoco.MjModel.from_xml_path(str(rich))
    model = kinid.load_robot(rich)
    identify_like(model)
    model.add_tracker("upper", pos=(0.01, 0.02, 0.03))
    model.add_tracker("site:torso", name="chest_marker", pos=(0.0, 0.01, 0.0))
    out = tmp_path / "elsewhere" / "deeper" / "identified.xml"
    model.to_mjcf(out)  # compiled by MuJoCo and FK-checked before it is written
    exported = mujoco.MjModel.from_xml_path(str(out))
    for size in SIZES:
        assert getattr(exported, size) == getattr(original, size), size
    assert exported.nsite == original.nsite + 2
    np.testing.assert_allclose(exported.body_mass, original.body_mass, rtol=1e-9, atol=0)
    np.testing.assert_allclose(exported.body_inertia, original.body_inertia, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(exported.jnt_limited, original.jnt_limited)
    assert exported.opt.timestep == original.opt.timestep
    np.testing.assert_allclose(exported.key_qpos, original.key_qpos)
    assert mujoco_fk_error(out, model, random_q(model)) <= 1e-9
    again = kinid.load_robot(out)
    assert sorted(again.frame_names) == sorted(model.frame_names)  # trackers now sites
    assert again.frame_kind("chest_marker") == "site"
    text = out.read_text()
    assert "<include" not in text and 'name="site_' in text  # unnamed sites keep their names
    assert f'meshdir="{rich.parent.resolve() / "assets"}"' in text


def test_unchanged_geometry_leaves_the_elements_as_written(rich: Path, tmp_path: Path) -> None:
    model = kinid.load_robot(rich)
    out = tmp_path / "same.xml"
    model.to_mjcf(out)
    source = etree.parse(str(rich)).getroot()
    written = etree.parse(str(out)).getroot()
    for tag in ("body", "site", "frame"):
        before = [dict(e.attrib) for e in source.iter(tag)]
        after = [dict(e.attrib) for e in written.iter(tag)]
        assert before == after, tag
    hip = next(e for e in written.iter("joint") if e.get("name") == "hip")
    assert hip.get("range") == "-45 45"  # degrees, as written


def test_changed_joint_is_written_in_the_files_angle_unit(rich: Path, tmp_path: Path) -> None:
    model = kinid.load_robot(rich)
    hinge = model.joint("a2")
    with torch.no_grad():
        for param in hinge.parameters():
            param.add_(0.01)
    out = tmp_path / "moved.xml"
    model.to_mjcf(out)
    element = next(
        e for e in etree.parse(str(out)).getroot().iter("joint") if e.get("name") == "a2"
    )
    assert element.get("ref") == "10"  # the ref is not identified: left as written (degrees)
    assert element.get("axis") != "1 0 0"
    assert mujoco_fk_error(out, model, random_q(model)) <= 1e-9


def test_failed_check_writes_nothing(rich: Path, tmp_path: Path, monkeypatch) -> None:
    import kinid.model.consumers as consumers

    model = kinid.load_robot(rich)
    out = tmp_path / "out.xml"
    out.write_text("previous")
    monkeypatch.setattr(consumers, "mujoco_fk_error", lambda *args: 0.5)
    with pytest.raises(ExportError, match=r"out\.xml: export not written: .* differ .* by 0\.5"):
        model.to_mjcf(out)
    assert out.read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.xml", "src"]


def test_source_mujoco_refuses_is_written_from_scratch(tmp_path: Path) -> None:
    """A kinematic-only file (no masses) is written by the writer, which adds what MuJoCo needs."""
    path = tmp_path / "kin.xml"
    path.write_text(
        '<mujoco><worldbody><body name="a"><joint name="j"/><site name="s" pos="1 0 0"/>'
        "</body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError):
        mujoco.MjModel.from_xml_path(str(path))
    model = kinid.load_robot(path)
    model.to_mjcf(tmp_path / "out.xml")
    assert mujoco_fk_error(tmp_path / "out.xml", model, random_q(model)) <= 1e-12


@pytest.mark.parametrize(
    "text",
    [
        "<mujoco/>",
        '<mujoco><worldbody><geom size="0.1"/></worldbody></mujoco>',
        '<mujoco><worldbody><site name="s" pos="1 2 3"/><body name="b" pos="0 1 0">'
        '<geom size="0.1"/></body></worldbody></mujoco>',
    ],
    ids=["empty", "world_geom", "fixed_frames"],
)
def test_models_without_moving_bodies(tmp_path: Path, text: str) -> None:
    path = tmp_path / "static.xml"
    path.write_text(text)
    model = kinid.load_robot(path)
    assert model.n_dof == 0
    poses = model.forward(torch.zeros(0))
    mj = mujoco.MjModel.from_xml_path(str(path))
    assert len(poses) == mj.nbody - 1 + mj.nsite
    assert mujoco_fk_error(path, model, torch.zeros(1, 0)) <= 1e-15
    model.to_mjcf(tmp_path / "out.xml")
    model.to_urdf(tmp_path / "out.urdf")
    if "s" in model.frame_names:
        assert np.allclose(poses["s"][:3, 3].detach().numpy(), [1, 2, 3])


def test_mujoco_warnings_leave_no_log_in_the_working_directory(tmp_path: Path, monkeypatch) -> None:
    """MuJoCo logs a deprecated attribute to MUJOCO_LOG.TXT; kinid's checks keep it quiet."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "old.xml"
    path.write_text(
        '<mujoco><compiler settotalmass="2"/><worldbody><body name="a"><joint name="j"/>'
        '<geom size="0.1"/></body></worldbody></mujoco>'
    )
    model = kinid.load_robot(path)
    model.to_mjcf(tmp_path / "out.xml")
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mujoco.MjModel.from_xml_path(str(tmp_path / "out.xml")).body_mass.sum() == 2
    assert (tmp_path / "MUJOCO_LOG.TXT").exists()  # MuJoCo itself does write one


def test_recordings_may_name_frames_by_kind(rich: Path) -> None:
    """``body:torso`` / ``site:torso`` in a recording (or through --map) are the model's frames."""
    from kinid.identify.stages.prepare import _frame_names

    model = kinid.load_robot(rich)
    poses = np.tile(np.eye(4), (3, 1, 1))
    recording = kinid.Recording({"body:torso": poses, "site:torso": poses, "upper": poses})
    renamed = _frame_names(model, recording)
    assert renamed.bodies == ["torso", "site:torso", "upper"]
    unknown = kinid.Recording({"body:nowhere": poses})
    assert _frame_names(model, unknown).bodies == ["body:nowhere"]  # the chain names it


def test_an_identify_run_exports_a_meshed_mjcf_that_loads_where_it_ends(
    rich: Path, tmp_path
) -> None:
    """The run's outputs are staged in a folder inside the run directory, then moved up."""
    import mujoco as mj

    model = kinid.load_robot(rich)
    recording, _truth, _ = kinid.simulate(model, 300, seed=1, track=["torso", "upper", "arm"])
    data = tmp_path / "take.npz"
    kinid.write_recording(recording, data)
    from click.testing import CliRunner

    from kinid.cli.main import cli

    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli,
        [
            "identify",
            "--robot",
            str(rich),
            "--data",
            str(data),
            "--out",
            str(out),
            "--epochs",
            "1",
            "--no-refine",
            "--no-explore",
            "--quiet",
        ],
    )
    assert result.exit_code == 0, result.output
    compiled = mj.MjModel.from_xml_path(str(out / "identified.xml"))  # the mesh is found
    assert compiled.nmesh == 1


def test_review_cases(tmp_path: Path) -> None:
    """A tracker on a world site, a ball range in a degree file, a float32 model, site names."""
    path = tmp_path / "cases.xml"
    path.write_text(
        '<mujoco><compiler angle="degree"/><worldbody><site name="ws" pos="0 0 1"/>'
        '<body name="b"><joint name="ball" type="ball" range="0 30"/><geom size="0.1"/>'
        "</body></worldbody></mujoco>"
    )
    model = kinid.load_robot(path)
    model.add_tracker("ws", name="marker", pos=(0.1, 0, 0))
    model.joint("ball").range = (0.0, 0.5)  # radians, as kinid holds it
    out = tmp_path / "out.xml"
    model.to_mjcf(out)
    compiled = mujoco.MjModel.from_xml_path(str(out))
    np.testing.assert_allclose(compiled.jnt_range[0], [0.0, 0.5], atol=1e-12)  # not 0.5°
    assert mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_SITE, "marker") >= 0
    single = kinid.load_robot(path).to(torch.float32)
    single.to_mjcf(tmp_path / "single.xml")  # checked in float64: float32's rounding is the file's
    clash = tmp_path / "clash.xml"
    clash.write_text(
        '<mujoco><worldbody><body name="foo"><geom size="0.1"/><site name="foo"/>'
        '<site name="site:foo"/></body></worldbody></mujoco>'
    )
    with pytest.raises(kinid.ModelStructureError, match="which another site is named"):
        kinid.load_robot(clash)
