"""xacro models: expanded with ROS's xacro, packages found as ROS finds them, errors in one line.

The fixture ``tests/models/xacro/ws/src`` is a workspace of two packages: the arm's description
(a macro in an included file, arguments, ``$(find)`` of itself and of the gripper package beside
it, ``package://`` meshes) and a gripper. ``tests/models/xacro/bad`` holds one bad file per error.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

import kinid
from kinid.errors import ModelFileError, ModelStructureError
from kinid.model.formats import xacro_expand
from kinid.model.formats.xacro_packages import PackageFinder
from kinid.model.formats.xacro_reader import xacro_record

HERE = Path(__file__).resolve().parent / "models" / "xacro"
WS = HERE / "ws" / "src"
ARM = WS / "kinid_arm_description" / "urdf" / "arm.urdf.xacro"
BAD = HERE / "bad"
ROS_ENV = ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH", "KINID_XACRO_ARGS", "KINID_PACKAGES")


@pytest.fixture(autouse=True)
def _no_ros(monkeypatch):
    for name in ROS_ENV:
        monkeypatch.delenv(name, raising=False)


def test_a_xacro_loads_with_its_arguments_and_records_them() -> None:
    model = kinid.load_robot(ARM, xacro_args={"prefix": "left_", "with_gripper": "false"})
    assert model.joint_names == [
        "left_shoulder_joint",
        "left_upper_arm_joint",
        "left_forearm_joint",
    ]
    assert model.source == str(ARM)
    record = xacro_record(model)
    assert record["args"] == {"prefix": "left_", "with_gripper": "false"}
    assert record["arg_values"] == {
        "prefix": "left_",
        "upper_length": "0.3",
        "with_gripper": "false",
    }
    assert record["packages"] == {
        "kinid_arm_description": str(WS / "kinid_arm_description"),
        "kinid_gripper": str(WS / "kinid_gripper"),
    }
    assert [Path(f).name for f in record["files"]] == [
        "arm.urdf.xacro",
        "link.xacro",
        "gripper.xacro",
    ]
    default = kinid.load_robot(ARM)
    assert default.joint_names[-1] == "finger_joint"
    # the argument reaches the geometry: the forearm sits upper_length above the elbow
    longer = kinid.load_robot(ARM, xacro_args={"upper_length": "0.5"})
    zero = torch.zeros(1, default.n_dof, dtype=torch.float64)
    z = [m(zero, frames=["forearm"])["forearm"][0, 2, 3].item() for m in (default, longer)]
    assert z[1] - z[0] == pytest.approx(0.2, abs=1e-12)


def test_the_expansion_is_the_urdf_written_and_read_back(tmp_path: Path) -> None:
    """An identified model of a xacro is written as URDF: the expansion, meshes as package://."""
    model = kinid.load_robot(ARM)
    out = tmp_path / "arm.urdf"
    model.to_urdf(out)
    text = out.read_text()
    assert "package://kinid_gripper/meshes/finger.stl" in text and "xacro" not in text
    again = kinid.load_robot(out)
    q = torch.rand(5, model.n_dof, dtype=torch.float64)
    a, b = model(q), again(q)
    assert all(torch.allclose(a[k], b[k], atol=1e-12) for k in a)


def test_unknown_xacro_arguments_are_refused_with_the_declared_ones() -> None:
    with pytest.raises(ModelFileError, match="--xacro-arg prefx: not an argument") as info:
        kinid.load_robot(ARM, xacro_args={"prefx": "left_"})
    assert "its arguments: prefix, upper_length, with_gripper" in str(info.value)


def _copy_ws(tmp_path: Path) -> Path:
    shutil.copytree(HERE / "ws", tmp_path / "ws")
    return tmp_path / "ws" / "src"


def test_packages_are_found_by_package_xml_above_and_beside_the_file() -> None:
    finder = PackageFinder(start=ARM)
    assert finder.find("kinid_gripper") == WS / "kinid_gripper"  # beside the arm's package
    assert finder.find("kinid_arm_description") == WS / "kinid_arm_description"  # above
    assert finder.resolve_uri("package://kinid_gripper/meshes/finger.stl").is_file()


def test_ros_package_path_and_ament_prefix_path_come_before_the_folders_around(
    tmp_path: Path, monkeypatch
) -> None:
    other = _copy_ws(tmp_path)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    assert PackageFinder(start=ARM).find("kinid_gripper") == other / "kinid_gripper"
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    share = tmp_path / "install" / "share"
    shutil.copytree(WS / "kinid_gripper", share / "kinid_gripper")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "install"))
    assert PackageFinder(start=ARM).find("kinid_gripper") == share / "kinid_gripper"
    # --package beats them all
    given = PackageFinder(start=ARM, given={"kinid_gripper": str(other / "kinid_gripper")})
    assert given.find("kinid_gripper") == other / "kinid_gripper"
    model = kinid.load_robot(ARM, packages={"kinid_gripper": str(other / "kinid_gripper")})
    assert xacro_record(model)["packages"]["kinid_gripper"] == str(other / "kinid_gripper")


def test_a_package_found_nowhere_names_it_and_where_kinid_looked(monkeypatch) -> None:
    monkeypatch.setenv("ROS_PACKAGE_PATH", "/nonexistent/ros1")
    with pytest.raises(ModelFileError) as info:
        kinid.load_robot(BAD / "no_package.urdf.xacro")
    text = str(info.value)
    assert text.startswith(f"{BAD / 'no_package.urdf.xacro'}:4: <xacro:include>: ")
    assert "ROS package 'kinid_no_such_package' not found" in text
    assert "ROS_PACKAGE_PATH (/nonexistent/ros1)" in text and "AMENT_PREFIX_PATH (unset" in text
    assert "--package kinid_no_such_package=DIR" in text and "\n" not in text


@pytest.mark.parametrize(
    ("name", "where", "reason"),
    [
        ("syntax.urdf.xacro", "syntax.urdf.xacro:5", "malformed XML: mismatched tag"),
        ("missing_include.urdf.xacro", "missing_include.urdf.xacro:4", "cannot read included file"),
        (
            "unknown_param.urdf.xacro",
            "unknown_param.urdf.xacro:6",
            "macro 'bar' has no parameter \"colour\"; its parameters: name",
        ),
        ("loop_a.xacro", "loop_b.xacro:3", "include loop: loop_a.xacro -> loop_b.xacro -> loop_a"),
        ("recursion.urdf.xacro", "recursion.urdf.xacro:5", "macro calls nested over 100 deep"),
        (
            "mesh_package.urdf.xacro",
            "mesh_package.urdf.xacro:6",
            "'kinid_no_such_meshes' not found",
        ),
        ("bad_urdf.urdf.xacro", "bad_urdf.urdf.xacro:5", "parent link 'nowhere' does not exist"),
    ],
)
def test_bad_xacro_is_one_line_naming_the_file_and_line(name: str, where: str, reason: str) -> None:
    with pytest.raises(ModelFileError) as info:
        kinid.load_robot(BAD / name)
    text = str(info.value)
    assert text.startswith(str(BAD / where) + ":"), text
    assert reason in text and "\n" not in text, text


def test_a_bad_urdf_in_the_expansion_keeps_its_kind() -> None:
    with pytest.raises(ModelStructureError, match="in the URDF bad_urdf.urdf.xacro expands to"):
        kinid.load_robot(BAD / "bad_urdf.urdf.xacro")


def _bomb(folder: Path, levels: int) -> Path:
    head = '<?xml version="1.0"?>\n<robot xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
    for level in range(levels):
        nxt = f'  <xacro:include filename="b{level + 1}.xacro"/>\n'
        (folder / f"b{level}.xacro").write_text(head + nxt * 2 + "</robot>\n")
    (folder / f"b{levels}.xacro").write_text(head + '  <link name="x"/>\n</robot>\n')
    top = folder / "bomb.urdf.xacro"
    top.write_text(
        head.replace("<robot ", '<robot name="bomb" ')
        + nxt.replace(f"b{levels}", "b0")
        + "</robot>\n"
    )
    return top


def test_an_include_bomb_and_deep_includes_are_refused(tmp_path: Path, monkeypatch) -> None:
    with pytest.raises(ModelFileError, match=r"over 1000 files included \(an include bomb\?\)"):
        kinid.load_robot(_bomb(tmp_path, 20))
    monkeypatch.setattr(xacro_expand, "MAX_INCLUDE_DEPTH", 3)
    with pytest.raises(ModelFileError, match="includes nested over 3 deep"):
        kinid.load_robot(_bomb(tmp_path, 4))


def test_a_macro_that_copies_too_much_is_refused(monkeypatch) -> None:
    monkeypatch.setattr(xacro_expand, "MAX_NODES", 20)
    with pytest.raises(ModelFileError, match="macro calls copy over 20 XML nodes") as info:
        kinid.load_robot(ARM)
    assert "link.xacro" in str(info.value) or "arm.urdf.xacro" in str(info.value)


def test_an_optional_include_that_is_missing_is_skipped(tmp_path: Path) -> None:
    path = tmp_path / "optional.urdf.xacro"
    path.write_text(
        '<robot name="o" xmlns:xacro="http://www.ros.org/wiki/xacro">'
        '<xacro:include filename="nothing.xacro" optional="true"/><link name="base"/></robot>'
    )
    assert kinid.load_robot(path).frame_names == ["base"]


def test_the_digest_covers_every_included_file(tmp_path: Path) -> None:
    from kinid.runs.inputs import input_digest, model_digest

    src = _copy_ws(tmp_path)
    arm = src / "kinid_arm_description" / "urdf" / "arm.urdf.xacro"
    before = model_digest(kinid.load_robot(arm), arm)
    assert before != input_digest(arm)
    gripper = src / "kinid_gripper" / "gripper.xacro"
    gripper.write_text(gripper.read_text().replace("0.02 0.05", "0.02 0.06"))
    assert model_digest(kinid.load_robot(arm), arm) != before


def test_the_environment_carries_the_options_to_worker_processes(monkeypatch) -> None:
    monkeypatch.setenv("KINID_XACRO_ARGS", json.dumps({"prefix": "right_"}))
    assert kinid.load_robot(ARM).joint_names[0] == "right_shoulder_joint"
    monkeypatch.setenv("KINID_XACRO_ARGS", "prefix:=x")
    with pytest.raises(ModelFileError, match="KINID_XACRO_ARGS must be a JSON object"):
        kinid.load_robot(ARM)


def test_the_xacro_format_is_registered() -> None:
    from kinid.model.load import model_format_for, model_suffixes

    assert model_format_for("robot.urdf.xacro").name == "xacro"
    assert model_format_for("robot.xacro").name == "xacro"
    assert model_suffixes()[".urdf.xacro"] == "xacro"
    assert ".xacro" not in model_suffixes(writable=True)
