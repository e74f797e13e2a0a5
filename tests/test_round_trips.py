"""Round trips are idempotent: export, read back, export again never grows links or link names.

Each trip moves every hinge's line a little (what identification does), writes the model, reads
the file back and checks the names (frames, and the file's links or bodies), the FK of every
frame and every joint's line against the model that was written. Over the bundled models, one
dm-control model and a spec with ``ref``, several joints in a body, sites and a free joint; then
through ``kinid identify`` itself, chaining its output model three times.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from lxml import etree

import kinid
from kinid.cli.main import cli
from kinid.model.joint_type import ROTATION
from tests.test_export import floating_model
from tests.test_urdf_reader import random_q, yourdfpy_poses

from .conftest import KNEE, REPO

TOL = 1e-9
TRIPS = 3
SUFFIX = {"urdf": ".urdf", "mjcf": ".xml"}
BUNDLED = sorted((REPO / "models").glob("*.urdf")) + sorted((REPO / "models").glob("*.xml"))


def _dm_control(name: str) -> Path | None:
    spec = importlib.util.find_spec("dm_control")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "suite" / name
    return path if path.is_file() else None


SOURCES = [pytest.param(p, id=p.name) for p in BUNDLED] + [
    pytest.param("dm_control/suite/cheetah.xml", id="dm_control-cheetah"),
    pytest.param("floating_spec", id="floating_spec"),
]


def _load(source) -> kinid.KinematicModel:
    if source == "floating_spec":
        return floating_model()
    if isinstance(source, str):
        path = _dm_control(Path(source).name)
        if path is None:
            pytest.skip("dm-control is not installed")
        return kinid.load_robot(path)
    return kinid.load_robot(source)


def _move_lines(model: kinid.KinematicModel, rng: np.random.Generator) -> None:
    """Tilt every hinge's axis and move its pivot a little, as identification would."""
    for joint in model.joints().values():
        if joint.type_name != "revolute":
            continue
        line = joint.lines()[0]
        axis = line.axis + rng.normal(0.0, 0.02, 3)
        joint.set_line(0, axis / np.linalg.norm(axis), line.point + rng.normal(0.0, 0.01, 3))


def _file_names(path: Path, fmt: str) -> list[str]:
    tags = ("link", "joint") if fmt == "urdf" else ("body", "joint", "site")
    root = etree.parse(str(path)).getroot()
    return [f"{e.tag}:{e.get('name')}" for e in root.iter(*tags)]


def _q_by_name(model: kinid.KinematicModel, q: torch.Tensor) -> dict[str, torch.Tensor]:
    return {name: q[:, list(model.joint_columns(name))] for name in model.joint_names}


def _q_for(model: kinid.KinematicModel, by_name: dict[str, torch.Tensor], n: int) -> torch.Tensor:
    q = torch.zeros(n, model.n_dof, dtype=torch.float64)
    for name in model.joint_names:
        columns = list(model.joint_columns(name))
        if columns:
            q[:, columns] = by_name[name]
    return q


def _world_lines(model: kinid.KinematicModel, q: torch.Tensor) -> dict[str, list]:
    """Joint name → its lines in the world at ``q``: ``(kind, axis, point)`` each."""
    frames = model.joint_frame_poses(q)
    out = {}
    for name, joint in model.joints().items():
        if joint.floating or not joint.dof_names():
            continue
        pose = frames[name].detach().numpy()
        out[name] = [
            (line.kind, pose[:3, :3] @ line.axis, pose[:3, :3] @ line.point + pose[:3, 3])
            for line in joint.lines()
            if line.axis is not None
        ]
    return out


def _check_same_geometry(written: kinid.KinematicModel, read: kinid.KinematicModel) -> None:
    """``read`` (the file ``written`` was exported to) has its FK and its joints' lines."""
    assert set(read.joint_names) >= {n for n in written.joint_names if written.joint_columns(n)}
    q = random_q(written, 8, seed=3)
    q_read = _q_for(read, _q_by_name(written, q), len(q))
    frames = [name for name in written.frame_names if name != "world"]
    assert set(frames) <= set(read.frame_names)
    with torch.no_grad():
        expected = written.forward(q, frames=frames)
        got = read.forward(q_read, frames=frames)
    for name in frames:
        err = (expected[name] - got[name]).abs().max().item()
        assert err < TOL, f"{name}: FK differs by {err:.3g}"
    lines, lines_read = _world_lines(written, q[0]), _world_lines(read, q_read[0])
    for name, expected_lines in lines.items():
        for (kind, axis, point), (_, axis_read, point_read) in zip(
            expected_lines, lines_read[name], strict=True
        ):
            np.testing.assert_allclose(axis_read, axis, atol=TOL, err_msg=name)
            if kind == ROTATION:
                np.testing.assert_allclose(point_read, point, atol=TOL, err_msg=name)


@pytest.mark.parametrize("fmt", ["urdf", "mjcf"])
@pytest.mark.parametrize("source", SOURCES)
def test_three_round_trips_keep_names_links_fk_and_lines(source, fmt, tmp_path):
    model = _load(source)
    if fmt == "urdf" and any(j.type_name == "ball" for j in model.joints().values()):
        pytest.skip("URDF has no ball joint")
    rng = np.random.default_rng(0)
    frame_names, file_names = [], []
    for trip in range(TRIPS):
        _move_lines(model, rng)
        path = tmp_path / f"trip{trip}{SUFFIX[fmt]}"
        kinid.write_model(model, path, format=fmt)
        read = kinid.load_robot(path)
        _check_same_geometry(model, read)
        frame_names.append(read.frame_names)
        file_names.append(_file_names(path, fmt))
        model = read
    assert frame_names[1] == frame_names[0] and frame_names[2] == frame_names[0]
    assert file_names[1] == file_names[0] and file_names[2] == file_names[0]


def test_an_unchanged_model_is_written_to_the_same_urdf(tmp_path):
    model = kinid.load_robot(KNEE)
    _move_lines(model, np.random.default_rng(1))
    model.to_urdf(tmp_path / "first.urdf")
    kinid.load_robot(tmp_path / "first.urdf").to_urdf(tmp_path / "second.urdf")
    assert (tmp_path / "second.urdf").read_text() == (tmp_path / "first.urdf").read_text()


_GROWN = """<robot name="knee">
  <link name="femur"/>
  <link name="tibia__knee__knee"/>
  <link name="tibia__knee"/>
  <link name="tibia"><visual><geometry><box size="0.1 0.1 0.4"/></geometry></visual></link>
  <joint name="knee" type="revolute">
    <origin xyz="0.01 -0.02 -0.4" rpy="0.1 0 0"/>
    <parent link="femur"/><child link="tibia__knee__knee"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="tibia__knee__tail" type="fixed">
    <origin xyz="-0.004 0.002 0.01"/>
    <parent link="tibia__knee__knee"/><child link="tibia__knee"/>
  </joint>
  <joint name="tibia__tail" type="fixed">
    <origin xyz="-0.006 0.018 0.003"/>
    <parent link="tibia__knee"/><child link="tibia"/>
  </joint>
</robot>
"""


def test_a_chain_grown_by_earlier_exports_is_folded_into_one_link(tmp_path):
    path = tmp_path / "grown.urdf"
    path.write_text(_GROWN)
    model = kinid.load_robot(path)
    assert model.frame_names == ["femur", "tibia"]
    np.testing.assert_allclose(
        model.joint("knee").lines()[0].point, [0.01, -0.02, -0.013], atol=1e-15
    )
    q = random_q(model, 4, seed=1)
    with torch.no_grad():
        poses = model.forward(q)
    for k in range(len(q)):
        reference = yourdfpy_poses(path, model.joint_names, q[k].numpy())
        for name in model.frame_names:
            err = np.abs(poses[name][k].detach().numpy() - reference[name]).max()
            assert err < TOL, f"{name}: {err:.3g}"
    model.to_urdf(tmp_path / "out.urdf")
    links = _file_names(tmp_path / "out.urdf", "urdf")
    assert links == [
        "link:femur",
        "link:tibia__knee",
        "link:tibia",
        "joint:knee",
        "joint:tibia__tail",
    ]


def test_a_link_of_the_users_is_not_folded(tmp_path):
    path = tmp_path / "own.urdf"
    path.write_text(
        _GROWN.replace(
            '<link name="tibia__knee"/>',
            '<link name="tibia__knee"><inertial><mass value="1"/></inertial></link>',
        )
    )
    names = kinid.load_robot(path).frame_names
    assert names == ["femur", "tibia__knee", "tibia"]


# --- through kinid identify --------------------------------------------------------------------


def _invoke(*args) -> object:
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def knee_data(tmp_path_factory) -> Path:
    """A ``kinid simulate`` recording of the knee (300 frames), made once."""
    sim = tmp_path_factory.mktemp("sim")
    result = _invoke("simulate", "--robot", KNEE, "--out", sim, "--frames", 300)
    assert result.exit_code == 0, result.output
    return sim / "data.npz"


def _identified(robot: Path, data: Path, out: Path) -> Path:
    result = _invoke(
        "identify", "--robot", robot, "--data", data, "--out", out, "--epochs", "2", "--quiet"
    )
    assert result.exit_code == 0, result.output
    return out / "identified.urdf"


def test_identified_urdf_converted_three_times_keeps_its_links(knee_data, tmp_path):
    path = _identified(KNEE, knee_data, tmp_path / "run")
    links = [_file_names(path, "urdf")]
    assert "link:tibia__knee_flexion" in links[0]  # the pivot moved: a helper link is written
    for trip in range(TRIPS):
        out = tmp_path / f"trip{trip}.urdf"
        result = _invoke("convert", path, out)
        assert result.exit_code == 0, result.output
        links.append(_file_names(out, "urdf"))
        path = out
    assert all(names == links[0] for names in links)


@pytest.mark.slow
def test_identify_three_times_from_its_own_output_keeps_the_links(knee_data, tmp_path):
    """The trackers the first export wrote are the next runs' trackers, not a second set."""
    robot, links, axes = KNEE, [], []
    for trip in range(TRIPS):
        robot = _identified(robot, knee_data, tmp_path / f"run{trip}")
        links.append(_file_names(robot, "urdf"))
        report = json.loads((tmp_path / f"run{trip}" / "report.json").read_text())
        axes.append(np.array(report["joints"]["knee_flexion"]["axis_in_parent"]))
    assert "link:femur__tracker" in links[0] and "link:femur__tracker__tracker" not in links[2]
    assert links[1] == links[0] and links[2] == links[0]
    for axis in axes[1:]:  # identified again from its own result: the same joint
        assert np.degrees(np.arccos(min(1.0, abs(float(axis @ axes[0]))))) < 0.05
