"""Every export checked for every joint type: unwritable kinds refused, the file read back by kinid.

A third-party planar joint (two slides in a plane, then a turn about its normal) is exported
honestly, with a URDF kind the writer cannot write (``planar``, which yourdfpy reads as fixed),
and with a wrong axis in a DOF the consumers' checks hold at ``qpos0``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import torch
from lxml import etree

import kinid
from kinid.errors import ExportError
from kinid.formatting import fmt_vec
from kinid.geometry import rodrigues
from kinid.model.consumers import CHECK_TOL, urdf_fk_error
from kinid.model.export_checks import configurations, reread_fk_error
from kinid.model.export_steps import URDF_KINDS, MjcfJoint, UnwritableKindError, UrdfStep
from kinid.model.formats.urdf_writer import urdf_tree
from kinid.model.joint_type import ROTATION, TRANSLATION, JointType
from kinid.model.spec import FrameSpec, JointSpec, ModelSpec

from . import universal_joint

MODELS = Path(__file__).resolve().parents[1] / "models"
BUNDLED = sorted(MODELS.glob("*.urdf")) + sorted(MODELS.glob("*.xml"))
U, V, N = np.eye(3)  # the plane's directions and its normal


class PlanarJoint(JointType):
    """``T(q) = Trans(q0·u + q1·v) · Rot(n, q2)``: a planar joint, written honestly."""

    type_name = "test_planar"
    ndof = 3
    dof_suffixes = (".x", ".y", ".r")

    def dof_kinds(self):
        return (TRANSLATION, TRANSLATION, ROTATION)

    def dof_limits(self):
        return [(-0.5, 0.5), None, None]

    def transform(self, q):
        rot = rodrigues(torch.tensor(N, dtype=q.dtype), q[:, 2])
        trans = q[:, :1] * torch.tensor(U, dtype=q.dtype) + q[:, 1:2] * torch.tensor(V)
        return rot, trans.to(q.dtype)

    def to_spec(self):
        return JointSpec(name=self.name, type=self.type_name, axis=N)

    def urdf_axes(self):
        return U, V, N

    def to_urdf(self):
        u, v, n = self.urdf_axes()
        kinds = ("prismatic", "prismatic", "continuous")
        limits = (self.dof_limits()[0], None, None)
        steps = [
            UrdfStep(np.eye(4), kind, axis, limit)
            for kind, axis, limit in zip(kinds, (u, v, n), limits, strict=True)
        ]
        return steps, np.eye(4)

    def to_mjcf(self):
        u, v, n = self.urdf_axes()
        names = (self.name, f"{self.name}__2", f"{self.name}__3")
        kinds = ("slide", "slide", "hinge")
        return [
            MjcfJoint({"name": name, "type": kind, "axis": fmt_vec(axis)})
            for name, kind, axis in zip(names, kinds, (u, v, n), strict=True)
        ]


class LyingPlanar(PlanarJoint):
    """Says its URDF form is one ``planar`` joint: a kind the URDF writer cannot write fully."""

    type_name = "lying_planar"
    urdf_types = ("planar",)  # kinid would read the file back with it

    def to_urdf(self):
        return [UrdfStep(np.eye(4), "planar", N)], np.eye(4)

    def to_mjcf(self):
        return [MjcfJoint({"name": self.name, "type": "planar", "axis": "0 0 1"})]


class SkewedPlanar(PlanarJoint):
    """Loadable, but its second slide goes along ``u`` again: wrong where ``q1 != 0`` only."""

    type_name = "skewed_planar"

    def urdf_axes(self):
        return U, U, N


class ShortPlanar(PlanarJoint):
    """Writes two moving joints for its three coordinates."""

    type_name = "short_planar"

    def to_urdf(self):
        steps, tail = super().to_urdf()
        return steps[:2], tail


def _plugin(cls):
    class Plugin:
        @kinid.hookimpl
        def register_joint_types(self, register):
            register(cls)

    return Plugin()


@pytest.fixture
def planar(register_plugin):
    """Register each planar variant as its own plugin, named after its type with ``-``."""
    for cls in (PlanarJoint, LyingPlanar, SkewedPlanar, ShortPlanar):
        register_plugin(_plugin(cls), name=cls.type_name.replace("_", "-"))


def _model(joint_type: str) -> kinid.KinematicModel:
    """A base, a carriage on the planar joint (at an offset), a tool fixed below it."""
    quat = np.array([np.cos(0.2), np.sin(0.2), 0.0, 0.0])
    frames = [
        FrameSpec("base", None),
        FrameSpec("carriage", "base", (0.1, 0.2, 0.3), quat, [JointSpec("slider", joint_type)]),
        FrameSpec("tool", "carriage", pos=(0.3, -0.1, 0.05), kind="site"),
    ]
    return kinid.KinematicModel(ModelSpec("table", frames))


def _write(model, path: Path) -> None:
    (model.to_urdf if path.suffix == ".urdf" else model.to_mjcf)(path)


# --- the step kinds ---------------------------------------------------------------------------


def test_a_step_of_a_kind_the_writer_cannot_write_is_refused_when_made():
    with pytest.raises(UnwritableKindError, match="'planar'.*revolute, continuous, prismatic"):
        UrdfStep(np.eye(4), "planar", N)
    with pytest.raises(ExportError, match="'universal'.*hinge, slide, ball, free"):
        MjcfJoint({"name": "j", "type": "universal"})
    assert UrdfStep(np.eye(4), "floating").type == "floating"
    assert MjcfJoint({"name": "j"}).attrs == {"name": "j"}  # MJCF's default: a hinge


@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_an_unwritable_kind_is_refused_naming_joint_body_and_plugin(planar, tmp_path, suffix):
    out = tmp_path / f"out{suffix}"
    with pytest.raises(ExportError) as caught:
        _write(_model("lying_planar"), out)
    message = str(caught.value)
    for part in ("'slider'", "'carriage'", "'planar'", "plugin 'lying-planar'", "lying_planar"):
        assert part in message
    if suffix == ".urdf":
        assert ", ".join(URDF_KINDS) in message
    else:
        assert "hinge, slide, ball, free" in message
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary file left


def test_too_few_steps_for_the_coordinates_is_refused_before_writing(planar, tmp_path):
    with pytest.raises(ExportError, match=r"'slider'.*short-planar.*2 coordinate.*has 3"):
        _model("short_planar").to_urdf(tmp_path / "out.urdf")
    assert list(tmp_path.iterdir()) == []


# --- kinid's own reading of every export --------------------------------------------------------


@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_a_wrong_axis_in_a_dof_the_consumers_hold_still_is_caught(planar, tmp_path, suffix):
    model = _model("skewed_planar")
    if suffix == ".urdf":  # the consumer's check alone passes it: it holds plugin joints still
        tree_path = tmp_path / "unchecked.urdf"
        tree_path.write_bytes(etree.tostring(urdf_tree(model)))
        assert urdf_fk_error(tree_path, model, configurations(model)) <= CHECK_TOL
        tree_path.unlink()
    out = tmp_path / f"out{suffix}"
    with pytest.raises(ExportError, match=r"export not written: kinid reads .* back") as caught:
        _write(model, out)
    assert "'carriage' is off by" in str(caught.value) or "'tool' is off by" in str(caught.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_an_honest_planar_joint_passes_in_every_dof(planar, tmp_path, suffix):
    model = _model("test_planar")
    out = tmp_path / f"out{suffix}"
    _write(model, out)
    fmt = "URDF" if suffix == ".urdf" else "MJCF"
    q = configurations(model)
    assert (q[1:] != q[0]).all()  # every DOF moves
    assert reread_fk_error(out, model, fmt, q)[0] <= CHECK_TOL


@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_the_universal_joint_passes_as_a_chain_of_hinges(register_plugin, tmp_path, suffix):
    from .test_joint_contract import ARM_URDF

    register_plugin(universal_joint, name="universal")
    source = tmp_path / "arm.urdf"
    source.write_text(ARM_URDF)
    model = kinid.load_robot(source)
    out = tmp_path / f"out{suffix}"
    _write(model, out)
    again = kinid.load_robot(out)
    assert {"wrist", "wrist__2"} <= set(again.joints())


def test_configurations_move_every_dof_within_a_sensible_range(planar):
    model = _model("test_planar")
    q = configurations(model, count=200).numpy()
    assert q.shape == (201, 3) and np.all(q[0] == 0)
    assert np.all(np.abs(q[:, 0]) <= 0.5)  # the limits
    assert np.all(np.abs(q[:, 1]) <= 1.0) and np.abs(q[:, 1]).max() > 0.9  # metres, unlimited
    assert np.all(np.abs(q[:, 2]) <= np.pi) and np.abs(q[:, 2]).max() > 3.0  # radians


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.name)
@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_bundled_models_export_and_read_back(tmp_path, path, suffix):
    model = kinid.load_robot(path)
    if suffix == ".urdf" and any(j.type_name == "ball" for j in model.joints().values()):
        pytest.skip("URDF has no ball joint")
    out = tmp_path / f"out{suffix}"
    _write(model, out)  # checked on the way
    q = configurations(model, count=8, seed=5)
    fmt = "URDF" if suffix == ".urdf" else "MJCF"
    assert reread_fk_error(out, model, fmt, q)[0] <= CHECK_TOL


def test_the_check_is_cheap_on_the_hand(tmp_path):
    model = kinid.load_robot(MODELS / "hand.urdf")
    out = tmp_path / "hand.urdf"
    model.to_urdf(out)
    q = configurations(model)
    start = time.perf_counter()
    reread_fk_error(out, model, "URDF", q)
    assert time.perf_counter() - start < 2.0  # tens of milliseconds on a laptop
