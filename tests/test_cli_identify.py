"""``kinid identify`` and ``kinid simulate`` driven in-process through click's CliRunner."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yourdfpy
from click.testing import CliRunner

from kinid.cli.main import cli
from kinid.runs.outputs import OUTPUT_FILES

from .conftest import REPO

ROBOT = REPO / "models" / "knee_1dof.urdf"
FRAMES = 300
JOINT_KEYS = {
    "parent_frame",
    "axis_in_parent",
    "point_in_parent",
    "child_frame",
    "axis_in_child",
    "point_in_child",
}


def _invoke(*args: str):
    return CliRunner().invoke(cli, [str(a) for a in args])


def _identify(data, out, *extra):
    """``kinid identify`` on the knee with 2 epochs; ``out=None`` keeps the default ``--out``."""
    args = ["identify", "--robot", ROBOT, "--data", data, "--epochs", "2", *extra]
    if out is not None:
        args += ["--out", out]
    return _invoke(*args)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """A ``kinid simulate`` directory of the knee (data.npz, truth.json), made once."""
    out = tmp_path_factory.mktemp("sim")
    result = _invoke("simulate", "--robot", ROBOT, "--out", out, "--frames", FRAMES)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def arrays(sim):
    """The simulated recording's arrays (femur, tibia, time, units)."""
    with np.load(sim / "data.npz") as data:
        return {key: data[key] for key in data.files}


@pytest.fixture(scope="module")
def run_dir(sim, tmp_path_factory):
    """A finished quiet run on the simulated data (seed 0)."""
    out = tmp_path_factory.mktemp("run") / "out"
    result = _identify(sim / "data.npz", out, "--quiet")
    assert result.exit_code == 0, result.output
    assert result.output == ""  # --quiet: no summary, no progress
    return out


def _npz(path, arrays, **changes):
    """Write ``arrays`` updated by ``changes`` (a value of None drops the key) as an npz."""
    content = {**arrays, **changes}
    np.savez(path, **{k: v for k, v in content.items() if v is not None})
    return path


# --- the happy path ---------------------------------------------------------------------------


def test_identify_writes_every_output_file(run_dir):
    assert sorted(p.name for p in run_dir.iterdir()) == sorted(OUTPUT_FILES)
    assert not [p for p in run_dir.parent.iterdir() if p.name.startswith(".")]  # no staging
    for figure in ("training.png", "axes.png"):  # drawn by the figure worker
        assert (run_dir / figure).read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_report_has_joints_metrics_config_versions_timing(run_dir):
    report = json.loads((run_dir / "report.json").read_text())
    joint = report["joints"]["knee_flexion"]
    assert JOINT_KEYS <= set(joint)
    assert joint["parent_frame"] == "femur" and joint["child_frame"] == "tibia"
    for key in ("axis_in_parent", "axis_in_child"):
        assert np.linalg.norm(joint[key]) == pytest.approx(1.0)
    for key in ("point_in_parent", "point_in_child"):
        assert len(joint[key]) == 3 and all(math.isfinite(v) for v in joint[key])
    metrics = report["metrics"]
    for key in ("train_mse", "val_mse", "val_pos_rmse_mm", "val_rot_rmse_deg"):
        assert math.isfinite(metrics[key]) and metrics[key] >= 0, key
    config = report["config"]
    assert config["reg"] == "ae" and config["encoder"] == "mlp" and config["seed"] == 0
    assert config["train"]["epochs"] == 2
    assert report["versions"] and all(isinstance(v, str) for v in report["versions"].values())
    assert report["timing"]["total"] > 0
    assert {"prepare", "autoencoder", "report"} <= set(report["timing"])
    assert report["data"]["frames"] == FRAMES


def test_angles_csv_has_time_and_joint_columns_one_row_per_frame(run_dir, arrays):
    with (run_dir / "angles.csv").open(newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time", "knee_flexion"]
    assert len(rows) == 1 + FRAMES
    np.testing.assert_allclose([float(r[0]) for r in rows[1:]], arrays["time"])
    assert all(math.isfinite(float(r[1])) for r in rows[1:])


def test_history_csv_has_rows(run_dir):
    with (run_dir / "history.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert rows
    assert {"warm-up", "autoencoder"} == {r["stage"] for r in rows}
    assert all(math.isfinite(float(r["val_mse"])) for r in rows)


def test_identified_models_load_in_yourdfpy_and_mujoco(run_dir):
    urdf = yourdfpy.URDF.load(
        str(run_dir / "identified.urdf"), build_scene_graph=False, load_meshes=False
    )
    assert "knee_flexion" in urdf.joint_map
    model = mujoco.MjModel.from_xml_path(str(run_dir / "identified.xml"))
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "knee_flexion") >= 0


def test_identified_urdf_matches_pytorch_kinematics(run_dir):
    import pytorch_kinematics as pk
    import torch

    import kinid

    chain = pk.build_chain_from_urdf((run_dir / "identified.urdf").read_bytes())
    ours = kinid.load_robot(run_dir / "identified.urdf")
    q = torch.linspace(0.0, 1.5, 5, dtype=torch.float64).unsqueeze(1)
    theirs = chain.to(dtype=torch.float64).forward_kinematics(q)["tibia"].get_matrix()
    assert torch.allclose(ours(q, frames=["tibia"])["tibia"], theirs, atol=1e-5)


def test_default_out_is_numbered_under_kinid_runs(sim, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(sim / "data.npz", tmp_path / "data.npz")
    first = _identify("data.npz", None)
    assert first.exit_code == 0, first.output
    assert "wrote kinid-runs/data-001/" in first.output  # the summary when not --quiet
    second = _identify("data.npz", None, "--quiet")
    assert second.exit_code == 0, second.output
    assert sorted(p.name for p in (tmp_path / "kinid-runs").iterdir()) == ["data-001", "data-002"]
    assert sorted(p.name for p in (tmp_path / "kinid-runs" / "data-002").iterdir()) == sorted(
        OUTPUT_FILES
    )


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_same_seed_repeats_and_another_seed_differs(sim, run_dir, tmp_path):
    data = sim / "data.npz"
    again = _identify(data, tmp_path / "again", "--quiet", "--seed", "0")
    other = _identify(data, tmp_path / "other", "--quiet", "--seed", "1")
    assert again.exit_code == 0 and other.exit_code == 0, again.output + other.output
    reference = (run_dir / "angles.csv").read_text()
    assert (tmp_path / "again" / "angles.csv").read_text() == reference
    assert (tmp_path / "other" / "angles.csv").read_text() != reference


# --- bad input: one line, non-zero exit, nothing written ---------------------------------------


def _body_not_in_model(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays, tibia=None, shin=arrays["tibia"])
    return ["--data", data], ["unknown body 'shin'", "available: femur, tibia"]


def _wrong_shape(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays, tibia=arrays["tibia"][:, :3])
    return ["--data", data], ["body 'tibia'", "(300, 3, 4)", "(frames, 4, 4)"]


def _not_orthonormal(tmp_path, arrays):
    tibia = arrays["tibia"].copy()
    tibia[7, :3, :3] *= 1.2
    data = _npz(tmp_path / "d.npz", arrays, tibia=tibia)
    return ["--data", data], ["body 'tibia'", "frame 7", "not orthonormal"]


def _all_nan(tmp_path, arrays):
    nan = np.full_like(arrays["tibia"], np.nan)
    data = _npz(tmp_path / "d.npz", arrays, femur=nan, tibia=nan)
    return ["--data", data], ["never tracked"]


def _never_together(tmp_path, arrays):
    femur, tibia = arrays["femur"].copy(), arrays["tibia"].copy()
    femur[FRAMES // 2 :] = np.nan
    tibia[: FRAMES // 2] = np.nan
    data = _npz(tmp_path / "d.npz", arrays, femur=femur, tibia=tibia)
    return ["--data", data], ["no frame measures the anchor 'femur' together with another body"]


def _infinite(tmp_path, arrays):
    tibia = arrays["tibia"].copy()
    tibia[3, 0, 3] = np.inf
    data = _npz(tmp_path / "d.npz", arrays, tibia=tibia)
    return ["--data", data], ["body 'tibia'", "infinite"]


def _too_few_frames(tmp_path, arrays):
    short = {k: (v[:10] if v.ndim else v) for k, v in arrays.items()}
    data = _npz(tmp_path / "d.npz", short)
    return ["--data", data], ["usable training frames (of 10)", "at least"]


def _unknown_reg(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays)
    return ["--data", data, "--reg", "nope"], [
        "unknown regularizer 'nope'; available: ae, ica",
        "vae",
    ]


def _unknown_encoder(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays)
    return ["--data", data, "--encoder", "nope"], ["unknown encoder 'nope'; available: direct, mlp"]


def _truncated_file(tmp_path, arrays):
    whole = _npz(tmp_path / "whole.npz", arrays).read_bytes()
    data = tmp_path / "d.npz"
    data.write_bytes(whole[: len(whole) // 2])
    return ["--data", data], ["d.npz", "cannot read as an npz archive"]


def _not_an_archive(tmp_path, arrays):
    data = tmp_path / "d.npz"
    data.write_text("time,femur.x\n0,1\n")
    return ["--data", data], ["d.npz", "not an npz archive"]


def _data_is_a_directory(tmp_path, arrays):
    data = tmp_path / "d.npz"
    data.mkdir()
    return ["--data", data], ["d.npz", "is a directory"]


def _missing_data(tmp_path, arrays):
    return ["--data", tmp_path / "nothere.npz"], ["nothere.npz", "no such file"]


def _missing_robot(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays)
    return ["--data", data, "--robot", tmp_path / "nothere.urdf"], [
        "nothere.urdf",
        "no such file",
    ]


def _out_is_a_file(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays)
    (tmp_path / "out").write_text("keep me")
    return ["--data", data], ["--out", "exists and is not a directory"]


def _out_not_empty(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "precious.txt").write_text("keep me")
    return ["--data", data], ["--out", "not empty; pass --force"]


def _option(*option, expected):
    def case(tmp_path, arrays):
        data = _npz(tmp_path / "d.npz", arrays)
        return ["--data", data, *option], expected

    return case


def _pickle_without_allow(tmp_path, arrays):
    data = tmp_path / "d.npy"
    np.save(data, arrays, allow_pickle=True)
    return ["--data", data], ["d.npy", "--allow-pickle"]


def _map_unknown_data_body(tmp_path, arrays):
    data = _npz(tmp_path / "d.npz", arrays)
    return ["--data", data, "--map", "Femur=femur"], [
        "--map names body 'Femur'",
        "data bodies: femur, tibia",
    ]


BAD_INPUTS = {
    "body not in model": _body_not_in_model,
    "wrong shape": _wrong_shape,
    "not orthonormal": _not_orthonormal,
    "all nan": _all_nan,
    "never measured together": _never_together,
    "infinite": _infinite,
    "too few frames": _too_few_frames,
    "unknown reg": _unknown_reg,
    "unknown encoder": _unknown_encoder,
    "truncated npz": _truncated_file,
    "text as npz": _not_an_archive,
    "data is a directory": _data_is_a_directory,
    "missing data": _missing_data,
    "missing robot": _missing_robot,
    "out is a file": _out_is_a_file,
    "out not empty": _out_not_empty,
    "val fraction 1.5": _option("--val-fraction", "1.5", expected=["--val-fraction", "1.5"]),
    "epochs -1": _option("--epochs", "-1", expected=["--epochs", "-1"]),
    "device tpu": _option("--device", "tpu", expected=["--device 'tpu'", "cpu", "cuda"]),
    "hidden=abc": _option("--encoder-option", "hidden=abc", expected=["hidden", "'abc'"]),
    "nosuch=1": _option(
        "--encoder-option",
        "nosuch=1",
        expected=["unknown option 'nosuch'", "valid options: activation, hidden"],
    ),
    "map nonsense": _option("--map", "nonsense", expected=["--map", "'nonsense'"]),
    "pickle without allow": _pickle_without_allow,
    "map unknown data body": _map_unknown_data_body,
}


def _snapshot(root):
    return {p: (p.read_bytes() if p.is_file() else None) for p in root.rglob("*")}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_fails_with_one_line_and_writes_nothing(case, arrays, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a default --out would land here
    extra, expected = BAD_INPUTS[case](tmp_path, arrays)
    before = _snapshot(tmp_path)
    args = ["identify", "--robot", ROBOT, "--out", tmp_path / "out", "--epochs", "2", "--quiet"]
    result = _invoke(*args, *extra)  # a later --robot overrides the first
    assert result.exit_code != 0, result.output
    assert isinstance(result.exception, SystemExit), result.exception
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert lines[0].startswith("Error:"), lines[0]
    assert "Traceback" not in result.output
    for fragment in expected:
        assert fragment in lines[0], (fragment, lines[0])
    assert _snapshot(tmp_path) == before  # no output dir, no staging dir, inputs untouched


# --- inputs that need a flag ------------------------------------------------------------------


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_force_replaces_a_non_empty_out_dir(sim, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    result = _identify(sim / "data.npz", out, "--quiet", "--force")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_pickled_npy_is_read_with_allow_pickle(arrays, tmp_path):
    data = tmp_path / "d.npy"
    np.save(data, arrays, allow_pickle=True)
    result = _identify(data, tmp_path / "out", "--quiet", "--allow-pickle")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["data"]["frames"] == FRAMES


def test_map_renames_a_data_body(arrays, tmp_path):
    data = _npz(tmp_path / "d.npz", arrays, femur=None, Femur=arrays["femur"])
    result = _identify(data, tmp_path / "out", "--quiet", "--map", "Femur=femur")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert sorted(report["data"]["bodies"]) == ["femur", "tibia"]
    assert report["joints"]["knee_flexion"]["parent_frame"] == "femur"


# --- kinid simulate ---------------------------------------------------------------------------


def test_simulate_writes_data_and_truth_like_a_report(sim, run_dir):
    assert sorted(p.name for p in sim.iterdir()) == [
        "data.npz",
        "start.urdf",
        "start.xml",
        "truth.json",
    ]
    truth = json.loads((sim / "truth.json").read_text())
    report = json.loads((run_dir / "report.json").read_text())
    assert set(truth["joints"]) == set(report["joints"]) == {"knee_flexion"}
    true_joint = truth["joints"]["knee_flexion"]
    # the report adds what only an estimate has: standard errors and identifiability
    estimate_only = {"std", "identifiability", "range_of_motion_deg", "nearest_axis"}
    assert set(true_joint) == set(report["joints"]["knee_flexion"]) - estimate_only
    assert JOINT_KEYS <= set(true_joint)
    np.testing.assert_allclose(true_joint["point_in_parent"], [0.004, -0.006, -0.425])
    with np.load(sim / "data.npz") as data:
        assert data["femur"].shape == data["tibia"].shape == (FRAMES, 4, 4)


def test_simulate_refuses_a_non_empty_dir_without_force(tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "old.txt").write_text("old")
    args = ["simulate", "--robot", ROBOT, "--out", out, "--frames", "50"]
    refused = _invoke(*args)
    assert refused.exit_code != 0
    assert isinstance(refused.exception, SystemExit)
    lines = [line for line in refused.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:") and "--force" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]
    forced = _invoke(*args, "--force")
    assert forced.exit_code == 0, forced.output
    assert {"data.npz", "truth.json"} <= {p.name for p in out.iterdir()}


def test_unreadable_data_file_fails_with_one_line(arrays, tmp_path, monkeypatch):
    data = _npz(tmp_path / "d.npz", arrays)
    real_open = Path.open

    def refuse(self, *args, **kwargs):  # chmod 000 does not stop root, so refuse by hand
        if self == data:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", refuse)
    result = _identify(data, tmp_path / "out", "--quiet")
    assert result.exit_code != 0
    assert isinstance(result.exception, SystemExit)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    assert "d.npz" in lines[0] and "Permission denied" in lines[0]
    assert not (tmp_path / "out").exists()
