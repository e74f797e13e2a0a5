"""URDF reader: forward kinematics against yourdfpy, kept data, and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import yourdfpy

import kinid
from kinid.errors import ModelFileError, ModelStructureError, UnknownNameError
from kinid.model.formats.urdf_reader import URDF_ELEMENTS, read_urdf, rpy_to_matrix

URDF_DIR = Path(__file__).parent / "models" / "urdf"
FIXTURES = sorted(URDF_DIR.glob("*.urdf"))


def random_q(model: kinid.KinematicModel, n: int, seed: int = 0) -> torch.Tensor:
    """``(n, n_dof)`` random coordinates inside the joint limits (``±3`` where unlimited)."""
    rng = np.random.default_rng(seed)
    ranges = model.joint_ranges().numpy()
    low = np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], -3.0)
    high = np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], 3.0)
    return torch.tensor(rng.uniform(low, high, size=(n, len(low))), dtype=torch.float64)


def yourdfpy_poses(path: Path, joint_names: list[str], q: np.ndarray) -> dict[str, np.ndarray]:
    """Every link's pose relative to the root link, by yourdfpy, for one configuration.

    ``q`` is given per kinid column; yourdfpy takes a dict by joint name (its list order counts a
    floating joint as one entry but six DOFs), and computes mimic joints itself.
    """
    urdf = yourdfpy.URDF.load(
        str(path),
        build_scene_graph=True,
        load_meshes=False,
        build_collision_scene_graph=False,
        load_collision_meshes=False,
    )
    urdf.update_cfg({name: float(value) for name, value in zip(joint_names, q, strict=True)})
    return {link: urdf.get_transform(link, urdf.base_link) for link in urdf.link_map}


def max_fk_error(path: Path, model: kinid.KinematicModel, q: torch.Tensor) -> float:
    """Largest entry difference between kinid's and yourdfpy's link poses over the rows of q."""
    with torch.no_grad():
        ours = model.forward(q)
    worst = 0.0
    for row in range(q.shape[0]):
        theirs = yourdfpy_poses(path, model.joint_names, q[row].numpy())
        for link, pose in theirs.items():
            worst = max(worst, float(np.abs(ours[link][row].numpy() - pose).max()))
    return worst


@pytest.mark.parametrize("path", FIXTURES, ids=lambda p: p.stem)
def test_fk_matches_yourdfpy(path: Path) -> None:
    model = kinid.load_robot(path)
    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    assert set(model.frame_names) == set(urdf.link_map)
    assert max_fk_error(path, model, random_q(model, 20)) <= 1e-9


def test_fixtures_cover_the_features() -> None:
    spec = read_urdf(URDF_DIR / "branching.urdf")
    types = {j.type for _f, j in spec.joints()}
    assert types == {"revolute", "prismatic", "fixed"}
    assert spec.frame("forearm").joints[0].range is None  # continuous
    np.testing.assert_array_equal(spec.frame("tool").joints[0].axis, [1.0, 0.0, 0.0])  # no <axis>
    assert read_urdf(URDF_DIR / "floating.urdf").frame("pelvis").joints[0].type == "free"
    mimic = read_urdf(URDF_DIR / "mimic.urdf").frame("finger_b").joints[0].mimic
    assert (mimic.leader, mimic.multiplier, mimic.offset) == ("finger_a_joint", -0.5, 0.1)


def test_spec_structure_and_kept_data() -> None:
    spec = read_urdf(URDF_DIR / "branching.urdf")
    names = [f.name for f in spec.frames]
    for frame in spec.frames[1:]:  # parents first
        assert names.index(frame.parent) < names.index(frame.name)
    root = spec.frames[0]
    assert (root.name, root.parent, root.kind) == ("base", None, "link")
    np.testing.assert_array_equal(root.pos, np.zeros(3))
    np.testing.assert_array_equal(root.quat, [1.0, 0.0, 0.0, 0.0])
    assert [t.split(">")[0].split()[0] for t in root.attrs[URDF_ELEMENTS]] == [
        "<inertial",
        "<visual",
        "<collision",
    ]
    assert spec.attrs[URDF_ELEMENTS][0].startswith("<material")
    yaw = spec.frame("shoulder").joints[0]
    assert yaw.name == "yaw" and yaw.range == (-3.0, 3.0)
    assert yaw.attrs["urdf:effort"] == "10" and yaw.attrs["urdf:velocity"] == "2"
    assert "damping" in yaw.attrs["urdf:extra"]
    assert spec.frame("right_branch").joints[0].name == "right_fixed"
    assert spec.world_name is None
    assert read_urdf(URDF_DIR / "floating.urdf").world_name == "world"


def test_origin_full_precision(tmp_path: Path) -> None:
    xyz = (0.123456789012345678, -9.87654321098765e-3, 1.0000000000000002)
    rpy = (0.31415926535897931, 1.5707963267948966, -2.718281828459045)
    path = tmp_path / "precise.urdf"
    origin = f'<origin xyz="{" ".join(map(repr, xyz))}" rpy="{" ".join(map(repr, rpy))}"/>'
    path.write_text(f"""<robot name="p"><link name="a"/><link name="b"/>
      <joint name="j" type="fixed"><parent link="a"/><child link="b"/>{origin}</joint></robot>""")
    frame = read_urdf(path).frame("b")
    np.testing.assert_array_equal(frame.pos, xyz)
    pose = kinid.load_robot(path).forward(torch.zeros(0))["b"].detach().numpy()
    assert np.abs(pose[:3, :3] - rpy_to_matrix(rpy)).max() < 1e-15


def _write(tmp_path: Path, body: str, name: str = "bad.urdf") -> Path:
    path = tmp_path / name
    path.write_text(body)
    return path


LINKS = '<link name="a"/><link name="b"/><link name="c"/>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<axis xyz="0 0 1"/>{extra}</joint>'
    )


BAD_ORIGIN = _joint("j1", "a", "b", extra='<origin xyz="1 x 2"/>')
SHORT_RPY = _joint("j1", "a", "b", extra='<origin rpy="1 2"/>')
BAD_LIMIT = _joint("j1", "a", "b", extra='<limit lower="low" upper="1"/>')
GHOST_MIMIC = _joint("j2", "b", "c", extra='<mimic joint="ghost"/>')

BAD = {
    "malformed": (
        '<robot name="r">\n<link name="a">\n</robot>',
        ModelFileError,
        ["malformed XML"],
        3,
    ),
    "no_robot": ('<model name="r"><link name="a"/></model>', ModelFileError, ["<robot>"], None),
    "missing_child": (
        f'<robot name="r">{LINKS}{_joint("j1", "a", "b")}{_joint("j2", "b", "zz")}</robot>',
        ModelStructureError,
        ["j2", "'zz'", "child"],
        None,
    ),
    "missing_parent": (
        f'<robot name="r">{LINKS}{_joint("j1", "nope", "b")}</robot>',
        ModelStructureError,
        ["j1", "'nope'", "parent"],
        None,
    ),
    "loop": (
        f'<robot name="r">{LINKS}<link name="d"/>{_joint("j1", "a", "b")}'
        f"{_joint('j2', 'c', 'd')}{_joint('j3', 'd', 'c')}</robot>",
        ModelStructureError,
        ["loop", "c", "d"],
        None,
    ),
    "loop_no_root": (
        f'<robot name="r"><link name="a"/><link name="b"/>{_joint("j1", "a", "b")}'
        f"{_joint('j2', 'b', 'a')}</robot>",
        ModelStructureError,
        ["loop", "a, b"],
        None,
    ),
    "two_roots": (
        f'<robot name="r">{LINKS}{_joint("j1", "a", "b")}</robot>',
        ModelStructureError,
        ["several root links", "a, c"],
        None,
    ),
    "two_parents": (
        f'<robot name="r">{LINKS}{_joint("j1", "a", "b")}{_joint("j2", "c", "b")}</robot>',
        ModelStructureError,
        ["two parent joints", "'b'", "j1", "j2"],
        None,
    ),
    "bad_number": (
        f'<robot name="r">{LINKS}{BAD_ORIGIN}{_joint("j2", "b", "c")}</robot>',
        ModelFileError,
        ["j1", "<origin>", "xyz"],
        None,
    ),
    "short_vector": (
        f'<robot name="r">{LINKS}{SHORT_RPY}{_joint("j2", "b", "c")}</robot>',
        ModelFileError,
        ["j1", "rpy", "3"],
        None,
    ),
    "bad_limit": (
        f'<robot name="r">{LINKS}{BAD_LIMIT}{_joint("j2", "b", "c")}</robot>',
        ModelFileError,
        ["j1", "<limit>", "lower"],
        None,
    ),
    "no_joint_name": (
        f'<robot name="r">{LINKS}<joint type="fixed"><parent link="a"/>'
        '<child link="b"/></joint></robot>',
        ModelFileError,
        ["<joint>", "no name"],
        None,
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input(tmp_path: Path, case: str) -> None:
    text, error, words, line = BAD[case]
    path = _write(tmp_path, text)
    with pytest.raises(error) as info:
        kinid.load_robot(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message
    if line is not None:
        assert info.value.line == line


def test_line_number_of_bad_element(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        f'<robot name="r">\n{LINKS}\n{_joint("j1", "a", "b")}\n'
        f"{_joint('j2', 'b', 'missing')}\n</robot>",
    )
    with pytest.raises(ModelStructureError) as info:
        read_urdf(path)
    assert info.value.line == 4 and f"{path}:4" in str(info.value)


def test_unknown_joint_type_lists_urdf_types(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        f'<robot name="r">{LINKS}{_joint("j1", "a", "b", kind="planar")}'
        f"{_joint('j2', 'b', 'c')}</robot>",
    )
    with pytest.raises(UnknownNameError) as info:
        kinid.load_robot(path)
    message = str(info.value)
    assert str(path) in message and "<joint name='j1'>" in message and "'planar'" in message
    for known in ("revolute", "continuous", "prismatic", "fixed", "floating"):
        assert known in info.value.available


# --- what yourdfpy reads, kinid reads -----------------------------------------------------------


def test_mimic_of_a_missing_joint_is_held_at_its_offset_as_yourdfpy_does(tmp_path: Path) -> None:
    ghost = _joint(
        "j2", "b", "c", extra='<origin xyz="0.1 0 0"/><mimic joint="ghost" offset="0.7"/>'
    )
    path = _write(tmp_path, f'<robot name="r">{LINKS}{_joint("j1", "a", "b")}{ghost}</robot>')
    model = kinid.load_robot(path)
    assert model.joint_names == ["j1"]  # j2 has no coordinate: it is held
    assert model.joint("j2").type_name == "fixed"
    q = torch.tensor([[0.0], [0.4], [-1.2]], dtype=torch.float64)
    assert max_fk_error(path, model, q) <= 1e-12
    c = model.forward(torch.zeros(1, dtype=torch.float64))["c"].detach().numpy()
    assert np.allclose(c[:2, :2], [[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])


def test_limit_without_lower_and_upper_is_unlimited(tmp_path: Path) -> None:
    wheel = _joint("w", "a", "b", extra='<limit effort="5" velocity="3"/>')
    slide = _joint("s", "b", "c", kind="prismatic", extra='<limit effort="5" velocity="3"/>')
    path = _write(tmp_path, f'<robot name="r">{LINKS}{wheel}{slide}</robot>')
    model = kinid.load_robot(path)
    assert torch.isinf(model.joint_ranges()).all()
    out = tmp_path / "out.urdf"
    model.to_urdf(out)
    again = kinid.load_robot(out)
    assert torch.isinf(again.joint_ranges()).all()  # written back without lower/upper
    model.to_mjcf(tmp_path / "out.xml")  # MuJoCo compiles it (checked on export): unlimited
    assert torch.isinf(kinid.load_robot(tmp_path / "out.xml").joint_ranges()).all()


def test_mimic_on_a_fixed_joint_is_kept_in_the_urdf_and_couples_nothing(tmp_path: Path) -> None:
    fixed = _joint("f", "b", "c", kind="fixed", extra='<mimic joint="j1"/>')
    path = _write(tmp_path, f'<robot name="r">{LINKS}{_joint("j1", "a", "b")}{fixed}</robot>')
    model = kinid.load_robot(path)
    assert model.mimic_of("f") is None
    model.to_mjcf(tmp_path / "out.xml")  # no equality on a joint MuJoCo never sees
    assert "<equality" not in (tmp_path / "out.xml").read_text()
    model.to_urdf(tmp_path / "out.urdf")
    assert '<mimic joint="j1"/>' in (tmp_path / "out.urdf").read_text()


def test_every_non_kinematic_joint_child_is_written_back(tmp_path: Path) -> None:
    extra = (
        '<dynamics damping="0.1"/><safety_controller k_velocity="1"/>'
        '<physics><ode><cfm>0.1</cfm></ode></physics><vendor:thing xmlns:vendor="urn:v" a="1"/>'
    )
    joints = _joint("j1", "a", "b", extra=extra) + _joint("j2", "b", "c")
    path = _write(tmp_path, f'<robot name="r">{LINKS}{joints}</robot>')
    model = kinid.load_robot(path)
    model.to_urdf(tmp_path / "out.urdf")
    text = (tmp_path / "out.urdf").read_text()
    for fragment in ("<dynamics", "<safety_controller", "<cfm>0.1</cfm>", "vendor:thing"):
        assert fragment in text, fragment
