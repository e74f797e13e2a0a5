"""pytorch-kinematics interop: pk chains as learnable models, models as pk chains."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch

import kinid
from kinid.errors import ExportError
from kinid.model.pk_import import from_pk_chain
from kinid.model.pk_interop import pk_joint_values, to_pk_chain
from tests.test_export import SPEC_MODELS

pk = pytest.importorskip("pytorch_kinematics")

REPO = Path(__file__).parents[1]
SOURCES = [
    "models/arm_7dof.urdf",
    "models/hand.urdf",
    "models/knee_3dof.xml",
    "models/hand.xml",
    "tests/models/urdf/branching.urdf",
]


def random_q(model: kinid.KinematicModel, n: int = 6, dtype=torch.float64) -> torch.Tensor:
    generator = torch.Generator().manual_seed(0)
    return (torch.rand(n, model.n_dof, generator=generator, dtype=torch.float64) * 2 - 1).to(dtype)


def pk_error(model: kinid.KinematicModel, chain, q: torch.Tensor) -> float:
    """Largest pose difference over the model's frames between kinid and pk."""
    with torch.no_grad():
        ours = model.forward(q)
        theirs = chain.forward_kinematics(pk_joint_values(model, chain, q).to(chain.dtype))
    missing = [n for n in model.frame_names if n not in theirs]
    assert not missing, missing
    return max(
        float((ours[n].to(chain.dtype) - theirs[n].get_matrix()).abs().max())
        for n in model.frame_names
    )


def models():
    out = [(s, kinid.load_robot(REPO / s)) for s in SOURCES]
    out += [("mimic", SPEC_MODELS["mimic"]())]
    return out


@pytest.mark.parametrize("name,model", models(), ids=[n for n, _ in models()])
def test_to_pk_chain_has_the_models_fk(name, model) -> None:
    with torch.no_grad():
        for param in model.parameters():  # an identified geometry, hinge pos and ref included
            param.add_(0.01)
    q = random_q(model)
    assert pk_error(model, to_pk_chain(model), q) <= 1e-12
    chain32 = model.to_pk_chain(dtype=torch.float32)
    assert chain32.dtype == torch.float32
    assert pk_error(model, chain32, q) <= 1e-6


@pytest.mark.parametrize("name,model", models(), ids=[n for n, _ in models()])
def test_round_trip_through_pk(name, model) -> None:
    chain = to_pk_chain(model)
    again = from_pk_chain(chain, name="again")
    q = random_q(model)
    pk_q = pk_joint_values(model, chain, q)
    columns = {n: i for i, n in enumerate(chain.get_joint_parameter_names())}
    again_q = pk_q[:, [columns[n] for n in again.joint_names]]
    with torch.no_grad():
        ours, back = model.forward(q), again.forward(again_q)
    assert max(float((ours[n] - back[n]).abs().max()) for n in model.frame_names) <= 1e-12


def test_floating_body_is_fixed_at_its_pose_in_the_model() -> None:
    model = kinid.load_robot(REPO / "tests/models/mjcf/radian_free.xml")
    with pytest.raises(ExportError, match="ball"):
        to_pk_chain(model)
    model = SPEC_MODELS["floating"]()
    balls = [n for n, j in model.joints().items() if j.type_name == "ball"]
    if balls:
        pytest.skip("fixture has a ball joint")
    assert model.floating_bodies()
    assert pk_error(model, to_pk_chain(model), random_q(model)) <= 1e-12


def test_from_pk_chain_reads_pks_own_urdf_parser() -> None:
    """pk parses URDF origins in float32: its FK and the model's agree to float32 resolution."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = pk.build_chain_from_urdf((REPO / "models/arm_7dof.urdf").read_bytes())
    chain = chain.to(dtype=torch.float64)
    model = from_pk_chain(chain)
    assert model.parameter_groups()["axes"]  # learnable
    names = chain.get_joint_parameter_names()
    pk_q = random_q(model)
    q = pk_q[:, [names.index(n) for n in model.joint_names]]
    with torch.no_grad():
        theirs = chain.forward_kinematics(pk_q)
        ours = model.forward(q)
    worst = max(float((ours[n] - theirs[n].get_matrix()).abs().max()) for n in model.frame_names)
    # the same float32-rounded origins; pk's axes are float32 unit vectors, not unit in float64
    assert worst <= 1e-7
    direct = kinid.load_robot(REPO / "models/arm_7dof.urdf")
    with torch.no_grad():
        exact = direct.forward(q)
    gap = max(float((ours[n] - exact[n]).abs().max()) for n in model.frame_names)
    assert 1e-10 < gap <= 2e-6  # what pk's float32 origins cost against kinid's own reader
    loss = sum(p[:, :3, 3].sum() for p in model.forward(q).values())
    loss.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters())


def test_pk_jacobian_of_an_identified_model() -> None:
    model = kinid.load_robot(REPO / "models/arm_7dof.urdf")
    chain = pk.SerialChain(to_pk_chain(model), model.frame_names[-1], dtype=torch.float64)
    q = random_q(model, 2)
    jac = chain.jacobian(pk_joint_values(model, chain, q))
    assert jac.shape == (2, 6, model.n_dof)
    # pk's linear Jacobian equals kinid's FK finite differences
    eps = 1e-7
    end = model.frame_names[-1]
    for k in range(model.n_dof):
        dq = torch.zeros_like(q)
        dq[:, k] = eps
        fd = (model.forward(q + dq)[end][:, :3, 3] - model.forward(q - dq)[end][:, :3, 3]) / (
            2 * eps
        )
        assert torch.allclose(jac[:, :3, k], fd.detach(), atol=1e-7)


FREE = """<mujoco><compiler angle="radian"/><worldbody>
<body name="torso" pos="0.1 0.2 0.8" quat="0.9 0.1 0.2 0.3"><freejoint name="root"/>
<geom size="0.1"/><site name="imu" pos="0 0 0.05"/>
<body name="thigh" pos="0 0.1 -0.1"><joint name="hip" axis="0 1 0" pos="0 0 0.02" ref="0.2"/>
<geom size="0.05"/></body></body></worldbody></mujoco>"""


def test_floating_base_as_root_link_loads_in_pk(tmp_path: Path) -> None:
    """The default export has a floating joint (pk refuses it); floating_base='root' loads."""
    (tmp_path / "free.xml").write_text(FREE)
    model = kinid.load_robot(tmp_path / "free.xml")
    default, rooted = tmp_path / "default.urdf", tmp_path / "rooted.urdf"
    model.to_urdf(default)
    assert 'type="floating"' in default.read_text()
    with pytest.raises(KeyError), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pk.build_chain_from_urdf(default.read_bytes())
    model.to_urdf(rooted, floating_base="root")  # checked against yourdfpy, relative to torso
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = pk.build_chain_from_urdf(rooted.read_bytes()).to(dtype=torch.float64)
    assert chain.get_joint_parameter_names() == ["hip"]
    q = random_q(model)
    with torch.no_grad():
        ours = model.forward(q)
        theirs = chain.forward_kinematics(pk_joint_values(model, chain, q))
    base = torch.linalg.inv(ours["torso"])
    for name in ("thigh", "imu"):
        assert torch.allclose(base @ ours[name], theirs[name].get_matrix(), atol=2e-6)


def test_floating_base_root_needs_one_floating_body(tmp_path: Path) -> None:
    model = kinid.load_robot(REPO / "models/arm_7dof.urdf")
    with pytest.raises(ExportError, match="exactly one floating body"):
        model.to_urdf(tmp_path / "x.urdf", floating_base="root")
    with pytest.raises(ExportError, match="expected one of joint, root"):
        model.to_urdf(tmp_path / "x.urdf", floating_base="base")
    assert not list(tmp_path.iterdir())
