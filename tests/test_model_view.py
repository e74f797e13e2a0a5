"""The model a plugin sees (:class:`kinid.ModelView`), and a third-party regularizer that uses it.

``tests/limits_regularizer.py`` is written against the public API only: it reads the joints'
per-DOF limits and q columns from the view, not from the model file.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.identify.chain import TrackedChain
from kinid.identify.learning.training import TrainSettings
from kinid.identify.run import IdentifyConfig, identify
from kinid.tools.simulate import simulate

from . import limits_regularizer, universal_joint
from .conftest import KNEE
from .test_joint_contract import ARM_URDF


@pytest.fixture
def arm(register_plugin, tmp_path):
    register_plugin(universal_joint, name="universal")
    path = tmp_path / "arm.urdf"
    path.write_text(ARM_URDF)
    return kinid.load_robot(path)


@pytest.fixture
def limits(register_plugin):
    register_plugin(limits_regularizer, name="kinid-limits")
    return limits_regularizer.LimitsRegularizer


def test_the_view_lists_joints_columns_kinds_and_limits_of_a_multi_dof_plugin_joint(arm):
    view = kinid.ModelView.of_model(arm, tracked=["upper", "hand"], read=["elbow"])
    assert view.coordinates == tuple(arm.joint_names) and view.n_dof == 3
    wrist = view.joint("wrist")
    assert wrist.type_name == "universal" and wrist.body == "hand" and wrist.ndof == 2
    assert wrist.columns == arm.joint_columns("wrist")
    assert wrist.coordinates == tuple(arm.joint_names[c] for c in wrist.columns)
    assert wrist.limits == ((-0.8, 0.9), (-0.5, 0.6))
    assert wrist.dof_kinds == ("rotation", "rotation") and wrist.read == (False, False)
    elbow = view.joint("elbow")
    assert elbow.read == (True,) and view.read_coordinates == ("elbow",)
    assert view.column("elbow") == arm.joint_columns("elbow")[0]
    assert view.coordinate_joint(wrist.coordinates[1]) is wrist
    torch.testing.assert_close(view.limits(), arm.joint_ranges())
    assert view.read_mask().tolist() == [c == "elbow" for c in view.coordinates]
    assert view.body_index("hand") == 1


def test_a_name_the_model_does_not_have_lists_the_valid_ones(arm):
    view = kinid.ModelView.of_model(arm, tracked=["upper", "hand"])
    with pytest.raises(kinid.UnknownNameError, match=r"unknown joint 'knee'; available: elbow"):
        view.joint("knee")
    with pytest.raises(kinid.UnknownNameError, match=r"unknown joint coordinate 'wrist'.*elbow"):
        view.column("wrist")  # a two-DOF joint's name is not a column
    with pytest.raises(kinid.UnknownNameError, match=r"unknown recorded body 'mid'"):
        view.body_index("mid")


def test_a_chain_with_joint_readings_marks_the_read_coordinates(arm):
    chain = TrackedChain(arm, ["upper", "hand"], readings=["elbow"])
    view = kinid.ModelView.of_chain(chain)
    assert view.read_coordinates == ("elbow",) and view.tracked == ("upper", "hand")


def _limits_on(view: kinid.ModelView, **options):
    reg = limits_regularizer.LimitsRegularizer(**options).double()
    reg.bind(view)
    return reg


def test_the_limits_penalty_is_zero_inside_and_quadratic_outside(arm):
    view = kinid.ModelView.of_model(arm, tracked=["upper", "hand"])
    reg = _limits_on(view)
    columns = [view.column(c) for c in ("elbow", *view.joint("wrist").coordinates)]
    q = torch.zeros(2, 3, dtype=torch.float64)
    q[0, columns] = torch.tensor([1.0, 0.0, 0.5], dtype=torch.float64)  # inside
    q[1, columns] = torch.tensor([2.5, -1.0, 0.5], dtype=torch.float64)  # 0.5 and 0.2 outside
    context = kinid.RegularizerContext(mask=torch.ones(2, 2, dtype=torch.bool), model=view)
    value = reg.penalty(kinid.Latent(q), context)
    assert float(value) == pytest.approx((0.5**2 + 0.2**2) / 2)
    only_elbow = _limits_on(view, joints=("elbow",))
    assert float(only_elbow.penalty(kinid.Latent(q), context)) == pytest.approx(0.5**2 / 2)


def test_the_limits_penalty_gradient_matches_finite_differences(arm):
    view = kinid.ModelView.of_model(arm, tracked=["upper", "hand"])
    reg = _limits_on(view)
    context = kinid.RegularizerContext(
        mask=torch.ones(4, 2, dtype=torch.bool),
        q_scale=torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64),
        model=view,
    )
    q = torch.tensor(np.random.default_rng(0).uniform(-3, 3, (4, 3)), requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: reg.penalty(kinid.Latent(x), context), (q,))


def test_a_run_binds_the_regularizer_once_and_shows_it_the_same_model(limits, short_knee):
    recording, _ = short_knee
    small = recording.select(np.arange(300))
    config = IdentifyConfig(
        reg="limits",
        seed=0,
        init="file",
        refine=False,
        warmup_epochs=1,
        train=TrainSettings(epochs=1, batch_size=100),
    )
    run = identify(kinid.load_robot(KNEE), small, config)
    reg = run.regularizer
    assert len(reg.bound) == 1
    view = reg.bound[0]
    assert view.coordinates == ("knee_flexion",) and view.tracked == tuple(small.bodies)
    assert view.joint("knee_flexion").limits == ((0.0, pytest.approx(2.0943951023931953)),)
    assert reg.seen and all(seen is not None and seen == view for seen in reg.seen)


def _excess(run, upper: float) -> float:
    angles = run.angles[:, 0]
    return float(np.mean(np.maximum(angles - upper, 0.0)))


def test_the_limits_regularizer_pulls_the_encoded_angles_inside_the_model_limits(limits, tmp_path):
    """A knee limited to 0.6 rad that the recording bends to 2 rad: the penalty bites."""
    tight = tmp_path / "knee.urdf"
    tight.write_text(KNEE.read_text().replace('upper="2.0943951023931953"', 'upper="0.6"'))
    recording, _, _ = simulate(kinid.load_robot(KNEE), 300, seed=5)
    excess = {}
    for reg, weight in (("ae", None), ("limits", 100.0)):
        config = IdentifyConfig(
            reg=reg,
            reg_weight=weight,
            seed=0,
            init="file",
            refine=False,
            warmup_epochs=2,
            train=TrainSettings(epochs=4, batch_size=64),
        )
        excess[reg] = _excess(identify(kinid.load_robot(tight), recording, config), 0.6)
    assert excess["ae"] > 0.05  # the data do leave the limits
    assert excess["limits"] < 0.5 * excess["ae"]


def test_a_coordinate_the_model_lacks_stops_identify_in_one_line_naming_the_plugin(
    limits, tmp_path
):
    recording, _, _ = simulate(kinid.load_robot(KNEE), 200, seed=1)
    data = tmp_path / "data.npz"
    kinid.write_recording(recording, data)
    out = tmp_path / "run"
    args = [
        "identify",
        "--robot",
        KNEE,
        "--data",
        data,
        "--reg",
        "limits",
        "-R",
        "joints=ankle",
        "--epochs",
        "1",
        "--out",
        out,
    ]
    result = CliRunner().invoke(cli, [str(a) for a in args])
    assert result.exit_code != 0 and isinstance(result.exception, SystemExit), result.output
    lines = [line for line in result.output.splitlines() if line.startswith("Error:")]
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    for fragment in ("--reg limits", "kinid-limits", "'ankle'", "knee_flexion"):
        assert fragment in lines[0], lines[0]
    assert not out.exists() or not any(out.iterdir())
