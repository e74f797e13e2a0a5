"""URDFs kinid writes load in pytorch-kinematics and give the same poses there."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

import kinid

from .conftest import REPO

pk = pytest.importorskip("pytorch_kinematics")

# pytorch-kinematics parses URDF origins through float32 (measured: 8.6e-8 m at 1 m), so the
# comparison cannot be tighter than float32 resolution.
PK_TOLERANCE = 2e-6


def _pk_poses(urdf_text: str, joint_values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = pk.build_chain_from_urdf(urdf_text.encode()).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    q = torch.tensor(np.stack([joint_values[n] for n in names], axis=1))
    return {k: v.get_matrix().numpy() for k, v in chain.forward_kinematics(q).items()}


@pytest.mark.parametrize("source", ["arm_6dof.urdf", "knee_3dof.xml", "hand.xml"])
def test_written_urdf_matches_pytorch_kinematics(tmp_path, source):
    model = kinid.load_robot(REPO / "models" / source)
    out = tmp_path / "written.urdf"
    model.to_urdf(out)
    rng = np.random.default_rng(0)
    ranges = model.joint_ranges().numpy()
    q = rng.uniform(
        np.maximum(ranges[:, 0], -1.0), np.minimum(ranges[:, 1], 1.0), size=(6, model.n_dof)
    )
    ours = {k: v.detach().numpy() for k, v in model(torch.tensor(q)).items()}
    # the written URDF's movable joints carry kinid's joint names; helper joints are fixed
    values = dict(zip(model.joint_names, q.T, strict=True))
    theirs = _pk_poses(out.read_text(), values)
    for name, pose in ours.items():  # both relative to the URDF root link (MJCF: "world")
        np.testing.assert_allclose(theirs[name], pose, atol=PK_TOLERANCE, err_msg=name)
