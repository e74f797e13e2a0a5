"""URDF and MJCF writers: round trips through kinid, yourdfpy and MuJoCo, precision, errors."""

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
from kinid.model.spec import FrameSpec, JointSpec, MimicSpec, ModelSpec
from tests.test_urdf_reader import random_q, yourdfpy_poses

MODELS = Path(__file__).parent / "models"
URDF_FIXTURES = sorted((MODELS / "urdf").glob("*.urdf"))
MJCF_FIXTURES = sorted((MODELS / "mjcf").glob("*.xml"))


def _quat(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def floating_model() -> kinid.KinematicModel:
    """MJCF-like tree: free root, hinge pos/ref, three joints in a body, slide, sites, trackers."""
    spec = ModelSpec(
        name="floating_spec",
        frames=[
            FrameSpec(
                "world_site", None, pos=(0.3, -0.1, 0.2), quat=_quat((1, 2, 3), 0.4), kind="site"
            ),
            FrameSpec(
                "torso",
                None,
                pos=(0.1, 0.2, 0.5),
                quat=_quat((0.2, -1, 0.3), 1.1),
                joints=[JointSpec("root", "free")],
            ),
            FrameSpec(
                "upper",
                "torso",
                pos=(0.1, 0.0, 0.02),
                quat=_quat((1, 1, 0), 0.7),
                joints=[
                    JointSpec(
                        "h1",
                        "revolute",
                        axis=(0, 0, 2),
                        pos=(0.01, -0.02, 0.03),
                        ref=0.3,
                        range=(-2.0, 2.0),
                    )
                ],
            ),
            FrameSpec(
                "multi",
                "upper",
                pos=(0.0, 0.1, 0.0),
                quat=_quat((0, 1, 1), -0.5),
                joints=[
                    JointSpec("a", "revolute", axis=(1, 0, 0), pos=(0.02, 0.0, 0.01), ref=-0.2),
                    JointSpec(
                        "s",
                        "prismatic",
                        axis=(0, 1, 0),
                        pos=(0.5, 0, 0),
                        ref=0.05,
                        range=(-0.1, 0.1),
                    ),
                    JointSpec("b", "revolute", axis=(1, 1, 0), pos=(0.0, 0.0, 0.02)),
                ],
            ),
            FrameSpec(
                "multi_site", "multi", pos=(0.01, 0.0, 0.0), quat=_quat((0, 0, 1), 2.5), kind="site"
            ),
            FrameSpec("welded", None, pos=(1.0, 1.0, 1.0), quat=_quat((3, 2, 1), 2.0)),
            FrameSpec(
                "slider",
                "welded",
                pos=(0, 0, 0.1),
                joints=[JointSpec("s2", "prismatic", axis=(1, 2, 2), ref=-0.03)],
            ),
        ],
    )
    model = kinid.KinematicModel(spec)
    model.add_tracker("multi", pos=(0.03, 0.01, -0.02), quat=_quat((1, 0, 1), 0.3))
    model.add_tracker(
        "multi_site", name="site_tracker", pos=(0.0, 0.02, 0.0), quat=_quat((0, 1, 0), -0.8)
    )
    return model


def mimic_model() -> kinid.KinematicModel:
    """A fixed-base tree with mimic joints (a hinge and a slide following a hinge with ref)."""
    spec = ModelSpec(
        name="mimic_spec",
        frames=[
            FrameSpec("base", None, pos=(0.0, 0.0, 0.3), quat=_quat((0, 0, 1), 0.3)),
            FrameSpec(
                "lead_link",
                "base",
                pos=(0.05, 0, 0),
                joints=[
                    JointSpec(
                        "lead",
                        "revolute",
                        axis=(0, 1, 0),
                        pos=(0.01, 0, 0.02),
                        ref=0.2,
                        range=(-1.0, 1.0),
                    )
                ],
            ),
            FrameSpec(
                "follow_link",
                "base",
                pos=(-0.05, 0, 0),
                quat=_quat((1, 0, 0), 0.2),
                joints=[
                    JointSpec(
                        "follow",
                        "revolute",
                        axis=(0, 1, 0),
                        pos=(0, 0, 0.01),
                        ref=0.1,
                        mimic=MimicSpec("lead", -0.7, 0.05),
                    )
                ],
            ),
            FrameSpec(
                "slide_link",
                "lead_link",
                pos=(0, 0, 0.04),
                joints=[
                    JointSpec(
                        "slide",
                        "prismatic",
                        axis=(0, 0, 1),
                        ref=0.02,
                        mimic=MimicSpec("lead", 0.5, 0.01),
                    )
                ],
            ),
        ],
    )
    return kinid.KinematicModel(spec)


SPEC_MODELS = {"floating": floating_model, "mimic": mimic_model}


def poses(model: kinid.KinematicModel, q: torch.Tensor, **kwargs) -> dict[str, np.ndarray]:
    with torch.no_grad():
        return {k: v.numpy() for k, v in model.forward(q, **kwargs).items()}


def fk_error(
    a: kinid.KinematicModel, b: kinid.KinematicModel, q: torch.Tensor, names=None, **kwargs
) -> float:
    """Largest pose difference over the frames ``names`` (default: all of ``a`` but ``world``)."""
    pa, pb = poses(a, q, **kwargs), poses(b, q, **kwargs)
    names = names or [n for n in a.frame_names if n != "world"]
    return max(float(np.abs(pa[n] - pb[n]).max()) for n in names)


def mujoco_qpos(mj: mujoco.MjModel, model: kinid.KinematicModel, q: np.ndarray) -> np.ndarray:
    """MuJoCo qpos for kinid's q: hinge/slide columns, ball rotvec → quat, mimics, free at qpos0."""
    qpos = mj.qpos0.copy()
    spec = model.to_spec()
    for _frame, joint in spec.joints():
        if joint.type in ("fixed", "free"):
            continue
        adr = mj.jnt_qposadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, joint.name)]
        if joint.mimic is not None:
            leader = q[model.joint_names.index(joint.mimic.leader)]
            qpos[adr] = joint.mimic.multiplier * leader + joint.mimic.offset
        elif joint.type == "ball":
            r = q[[model.joint_names.index(joint.name + s) for s in (".rx", ".ry", ".rz")]]
            angle = np.linalg.norm(r)
            axis = r / angle if angle > 0 else np.zeros(3)
            qpos[adr : adr + 4] = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
        else:
            qpos[adr] = q[model.joint_names.index(joint.name)]
    return qpos


def mujoco_error(
    path: Path, model: kinid.KinematicModel, q: torch.Tensor, strict: bool = True
) -> float:
    """Largest difference between MuJoCo's ``mj_kinematics`` of ``path`` and kinid's FK of model.

    Frames are matched as kinid reads ``path`` (unnamed elements by their MuJoCo ids), through
    :func:`kinid.model.consumers.mujoco_fk_error`, which the corpus tests check on third-party
    files; ``strict`` is kept for the callers (every frame must be in the file either way).
    """
    return mujoco_fk_error(path, model, q)


def yourdfpy_error(path: Path, model: kinid.KinematicModel, q: torch.Tensor) -> float:
    """Largest difference between yourdfpy's link poses of ``path`` and kinid's FK of model."""
    ours = poses(model, q)
    worst = 0.0
    for row in range(q.shape[0]):
        theirs = yourdfpy_poses(path, model.joint_names, q[row].numpy())
        for name in model.frame_names:
            worst = max(worst, float(np.abs(ours[name][row] - theirs[name]).max()))
    return worst


def assert_round_trip(
    model: kinid.KinematicModel, out: Path, q: torch.Tensor
) -> kinid.KinematicModel:
    """Write ``model`` to ``out`` (format by extension), reload it, and check names and FK.

    The written MJCF is also checked against MuJoCo, the written URDF against yourdfpy.
    """
    model.to_urdf(out) if out.suffix == ".urdf" else model.to_mjcf(out)
    again = kinid.load_robot(out)
    assert again.joint_names == model.joint_names
    assert fk_error(model, again, q) <= 1e-9
    if out.suffix == ".urdf":
        assert yourdfpy_error(out, model, q[:5]) <= 1e-9
    else:
        assert mujoco_error(out, model, q) <= 1e-9
    return again


def _perturb(model: kinid.KinematicModel, seed: int = 1) -> None:
    """Move every learnable parameter by random values with 15 significant digits."""
    rng = np.random.default_rng(seed)
    with torch.no_grad():
        for param in model.parameters():
            delta = np.array([float(f"{v:.14e}") for v in rng.uniform(-0.05, 0.05, param.numel())])
            param.add_(torch.tensor(delta, dtype=param.dtype).reshape(param.shape))


# --- URDF sources ---------------------------------------------------------------------------


@pytest.mark.parametrize("path", URDF_FIXTURES, ids=lambda p: p.stem)
def test_urdf_to_urdf(tmp_path: Path, path: Path) -> None:
    model = kinid.load_robot(path)
    out = tmp_path / "out.urdf"
    model.to_urdf(out)
    again = kinid.load_robot(out)
    assert again.joint_names == model.joint_names
    assert again.frame_names == model.frame_names  # no helper links for plain URDF joints
    assert set(again.joints()) == set(model.joints())
    q = random_q(model, 20)
    assert fk_error(model, again, q) <= 1e-9
    assert yourdfpy_error(out, model, q[:5]) <= 1e-9
    spec, spec2 = model.to_spec(), again.to_spec()
    # link XML and joint data survive
    for frame, frame2 in zip(spec.frames, spec2.frames, strict=True):
        assert frame.attrs == frame2.attrs
        for joint, joint2 in zip(frame.joints, frame2.joints, strict=True):
            assert (joint.type, joint.range, joint.mimic, joint.attrs) == (
                joint2.type,
                joint2.range,
                joint2.mimic,
                joint2.attrs,
            )
    assert spec.attrs == spec2.attrs


@pytest.mark.parametrize("path", URDF_FIXTURES, ids=lambda p: p.stem)
def test_urdf_to_mjcf(tmp_path: Path, path: Path) -> None:
    model = kinid.load_robot(path)
    assert_round_trip(model, tmp_path / "out.xml", random_q(model, 20))


def test_urdf_inertial_becomes_mjcf_inertial(tmp_path: Path) -> None:
    model = kinid.load_robot(MODELS / "urdf" / "branching.urdf")
    out = tmp_path / "out.xml"
    model.to_mjcf(out)
    mj = mujoco.MjModel.from_xml_path(str(out))
    base = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "base")
    assert mj.body_mass[base] == 2.0
    np.testing.assert_allclose(mj.body_ipos[base], [0, 0, 0.05], atol=1e-15)
    np.testing.assert_allclose(sorted(mj.body_inertia[base]), [0.01, 0.01, 0.02], atol=1e-15)
    shoulder = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "shoulder")
    assert mj.body_mass[shoulder] == 0.001  # kinematic-only link: the small default


# --- ModelSpec (MJCF-like) sources -----------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SPEC_MODELS))
@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_spec_model_round_trips(tmp_path: Path, name: str, suffix: str) -> None:
    model = SPEC_MODELS[name]()
    assert_round_trip(model, tmp_path / f"out{suffix}", random_q(model, 20))


def test_floating_root_pose_survives(tmp_path: Path) -> None:
    model = floating_model()
    q = random_q(model, 4)
    root = torch.eye(4, dtype=torch.float64).repeat(4, 1, 1)
    root[:, :3, 3] = torch.tensor([[0.1, 0.2, 0.3], [1, 2, 3], [-1, 0, 0.5], [0, 0, 0]])
    root[1, :3, :3] = torch.tensor(kinid.geometry.np_quat_to_matrix(_quat((1, 2, 3), 1.0)))
    for writer, suffix in (("to_urdf", ".urdf"), ("to_mjcf", ".xml")):
        out = tmp_path / f"out{suffix}"
        getattr(model, writer)(out)
        again = kinid.load_robot(out)
        assert again.floating_bodies() == ["torso"]
        assert fk_error(model, again, q, root_poses={"torso": root}) <= 1e-9


def test_urdf_helper_link_names(tmp_path: Path) -> None:
    out = tmp_path / "out.urdf"
    floating_model().to_urdf(out)
    robot = etree.parse(str(out)).getroot()
    joints = {
        j.get("name"): (j.get("type"), j.find("parent").get("link"), j.find("child").get("link"))
        for j in robot.iter("joint")
    }
    links = [link.get("name") for link in robot.iter("link")]
    assert links[0] == "world"
    assert joints["root"] == ("floating", "world", "torso")
    assert joints["h1"] == ("revolute", "torso", "upper__h1")  # hinge pos != 0 needs a tail
    assert joints["upper__tail"] == ("fixed", "upper__h1", "upper")
    assert joints["a"] == ("continuous", "upper", "multi__a")
    assert joints["s"] == ("prismatic", "multi__a", "multi__s")
    assert joints["b"] == ("continuous", "multi__s", "multi__b")
    assert joints["multi__tail"] == ("fixed", "multi__b", "multi")
    assert joints["multi_site__fixed"] == ("fixed", "multi", "multi_site")
    assert joints["multi__tracker__fixed"] == ("fixed", "multi", "multi__tracker")
    assert joints["site_tracker__fixed"] == ("fixed", "multi_site", "site_tracker")
    assert joints["world_site__fixed"] == ("fixed", "world", "world_site")
    assert joints["welded__fixed"] == ("fixed", "world", "welded")
    assert joints["s2"] == ("prismatic", "welded", "slider")  # pos = 0: no helper link


def test_mimic_export(tmp_path: Path) -> None:
    model = mimic_model()
    model.to_urdf(tmp_path / "out.urdf")
    mimic = etree.parse(str(tmp_path / "out.urdf")).find(".//joint[@name='follow']/mimic")
    assert (mimic.get("joint"), float(mimic.get("multiplier")), float(mimic.get("offset"))) == (
        "lead",
        -0.7,
        0.05,
    )
    out = tmp_path / "out.xml"
    model.to_mjcf(out)
    mj = mujoco.MjModel.from_xml_path(str(out))
    assert mj.neq == 2
    data = mujoco.MjData(mj)
    for q in random_q(model, 5):  # MuJoCo's equality residual is zero where kinid's mimic holds
        data.qpos[:] = mujoco_qpos(mj, model, q.numpy())
        mujoco.mj_forward(mj, data)
        rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert rows.sum() == 2
        assert np.abs(data.efc_pos[rows]).max() < 1e-12
        data.qpos[:] += 0.01
        mujoco.mj_forward(mj, data)
        rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert np.abs(data.efc_pos[rows]).max() > 1e-4  # and not where it does not


# --- MJCF sources (the MJCF reader) ------------------------------------------------------------


@pytest.mark.parametrize("path", MJCF_FIXTURES, ids=lambda p: p.stem)
def test_mjcf_to_mjcf(tmp_path: Path, path: Path) -> None:
    model = kinid.load_robot(path)
    out = tmp_path / "out.xml"
    model.to_mjcf(out)
    q = random_q(model, 20)
    assert mujoco_error(out, model, q) <= 1e-9
    assert mujoco_error(path, model, q, strict=False) <= 1e-9  # the source: checks the harness
    again = kinid.load_robot(out)
    assert again.frame_names == model.frame_names and again.joint_names == model.joint_names
    assert fk_error(model, again, q) <= 1e-9


@pytest.mark.parametrize("path", MJCF_FIXTURES, ids=lambda p: p.stem)
def test_ball_to_urdf_is_an_export_error(tmp_path: Path, path: Path) -> None:
    model = kinid.load_robot(path)
    balls = [name for name, joint in model.joints().items() if joint.type_name == "ball"]
    assert balls
    with pytest.raises(ExportError, match=balls[0]):
        model.to_urdf(tmp_path / "out.urdf")


def test_mjcf_without_ball_to_urdf(tmp_path: Path) -> None:
    """An MJCF file (hinge pos/ref, slide, several joints, free root, sites) through URDF."""
    path = tmp_path / "src.xml"
    floating_model().to_mjcf(path)
    model = kinid.load_robot(path)
    out = tmp_path / "out.urdf"
    model.to_urdf(out)
    again = kinid.load_robot(out)
    q = random_q(model, 20)
    assert fk_error(model, again, q) <= 1e-9
    assert yourdfpy_error(out, model, q[:5]) <= 1e-9
    again.to_mjcf(tmp_path / "back.xml")
    assert mujoco_error(tmp_path / "back.xml", model, q) <= 1e-9


# --- precision and learned geometry ----------------------------------------------------------

ALL_SOURCES = {
    **{f"urdf:{p.stem}": (lambda p=p: kinid.load_robot(p)) for p in URDF_FIXTURES},
    **{f"mjcf:{p.stem}": (lambda p=p: kinid.load_robot(p)) for p in MJCF_FIXTURES},
    **{f"spec:{k}": v for k, v in SPEC_MODELS.items()},
}


@pytest.mark.parametrize("fmt", ["urdf", "mjcf"])
@pytest.mark.parametrize("source", sorted(ALL_SOURCES))
def test_trained_geometry_full_precision(tmp_path: Path, source: str, fmt: str) -> None:
    model = ALL_SOURCES[source]()
    if fmt == "urdf" and any(j.type_name == "ball" for j in model.joints().values()):
        pytest.skip("URDF has no ball joint")
    q = random_q(model, 10, seed=3)
    before = poses(model, q)
    _perturb(model)
    after = poses(model, q)
    assert max(np.abs(before[n] - after[n]).max() for n in after) > 1e-3  # geometry did change
    out = tmp_path / f"out.{'urdf' if fmt == 'urdf' else 'xml'}"
    getattr(model, f"to_{fmt}")(out)
    again = kinid.load_robot(out)
    assert fk_error(model, again, q) <= 1e-12
    if fmt == "mjcf":
        assert mujoco_error(out, model, q[:3]) <= 1e-12


def test_rpy_reproduces_rotations_at_gimbal_lock(tmp_path: Path) -> None:
    from kinid.model.formats.urdf_reader import rpy_to_matrix
    from kinid.model.formats.urdf_writer import matrix_to_rpy

    rng = np.random.default_rng(7)
    rotations = [
        rpy_to_matrix((r, s * np.pi / 2 + e, y))
        for r, y in rng.uniform(-3, 3, (20, 2))
        for s in (-1, 1)
        for e in (0.0, 1e-9, -1e-7)
    ]
    rotations += [kinid.geometry.np_quat_to_matrix(q) for q in rng.normal(size=(50, 4))]
    for rot in rotations:
        assert np.abs(rpy_to_matrix(matrix_to_rpy(rot)) - rot).max() < 1e-14
    frames = [FrameSpec("root", None)] + [
        FrameSpec(f"f{i}", "root", pos=(i, 0, 0), quat=kinid.geometry.np_matrix_to_quat(rot))
        for i, rot in enumerate(rotations[:12])
    ]
    model = kinid.KinematicModel(ModelSpec("gimbal", frames))
    model.to_urdf(tmp_path / "out.urdf")
    assert fk_error(model, kinid.load_robot(tmp_path / "out.urdf"), torch.zeros(1, 0)) < 1e-14


HAND_INIT = (
    Path(__file__).resolve().parents[2] / "shared" / "data" / "hand_testbench" / "hand_init.xml"
)
EXAMPLE_MJCF = sorted((Path(__file__).resolve().parents[1] / "models").glob("*.xml")) + [HAND_INIT]


@pytest.mark.parametrize("path", EXAMPLE_MJCF, ids=lambda p: p.name)
@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_example_mjcf_files_round_trip(tmp_path: Path, path: Path, suffix: str) -> None:
    """models/*.xml and the real, kinematic-only hand_init.xml (its MJCF output must compile)."""
    if not path.exists():
        pytest.skip(f"{path} is not available")
    model = kinid.load_robot(path)
    assert_round_trip(model, tmp_path / f"out{suffix}", random_q(model, 20))
