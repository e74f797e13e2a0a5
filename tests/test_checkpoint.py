"""Checkpoints: atomic writes, resuming a stopped run bit for bit, Ctrl-C, refused resumes."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

import kinid
from kinid.atomic import WriteError, atomic_write
from kinid.cli.main import cli
from kinid.identify.config import IdentifyConfig
from kinid.identify.learning.regularizer import Regularizer
from kinid.identify.learning.training import Trainer, TrainSettings
from kinid.identify.run import DEFAULT_STAGES, identify
from kinid.identify.stages.autoencoder import AutoencoderStage
from kinid.identify.stages.initial_guess import InitialGuessStage
from kinid.runs.checkpoint import Checkpointer, CheckpointError
from kinid.runs.layout import CHECKPOINT_FILE, INPUTS_FILE
from kinid.runs.outputs import OUTPUT_FILES
from kinid.tools.simulate import simulate

from .conftest import REPO, StopOnce

ROBOT = REPO / "models" / "knee_1dof.urdf"
FRAMES = 300
# 270 training frames in batches of 64: 5 steps an epoch
# all 12 epochs (no plateau stop), so that the run is still inside the autoencoder when it is killed
CLI_ARGS = ("--epochs", "12", "--plateau-patience", "0", "--batch-size", "64", "--seed", "4",
            "--checkpoint-every", "0")  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    """One CPU thread, as the subprocesses get (OMP_NUM_THREADS=1): same arithmetic."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def recording():
    rec, _, _ = simulate(kinid.load_robot(ROBOT), FRAMES, noise_mm=0.3, noise_deg=0.1, seed=1)
    return rec


def _state(run) -> dict[str, torch.Tensor]:
    """Every tensor of the run's modules, by name."""
    out = {}
    for name in ("chain", "encoder", "regularizer"):
        for key, value in getattr(run, name).state_dict().items():
            out[f"{name}.{key}"] = value
    return out


def _history(outcome) -> list[dict]:
    return [{k: v for k, v in row.as_dict().items() if k != "time_s"} for row in outcome.history]


def _assert_same_run(a, b) -> None:
    """Bit-identical parameters, angles, report joints and metrics, history (wall time aside)."""
    sa, sb = _state(a), _state(b)
    assert sa.keys() == sb.keys()
    for key in sa:
        assert torch.equal(sa[key], sb[key]), key
    assert np.array_equal(a.angles, b.angles, equal_nan=True)
    assert a.report["joints"] == b.report["joints"]
    assert a.report["metrics"] == b.report["metrics"]
    assert a.report["training"] == b.report["training"]
    assert _history(a.outcome) == _history(b.outcome)
    assert _history(a.warmup) == _history(b.warmup)


class _Interrupt:
    """Raises KeyboardInterrupt between two Adam steps, in the middle of an epoch.

    ``autoencoder``: at the second step after the autoencoder's evaluation of ``epoch``;
    ``warm-up``: at the ``epoch * 5 + 2``-th step of the run (the warm-up comes first; 5 steps
    an epoch).
    """

    def __init__(self, monkeypatch, stage: str, epoch: int) -> None:
        self.stage, self.epoch, self.fired = stage, epoch, False
        self.armed = 0 if stage == "warm-up" else None
        until = 5 * epoch + 2 if stage == "warm-up" else 2
        step = Trainer._step

        def interrupting(trainer, frames):
            if self.armed is not None:
                self.armed += 1
                if self.armed == until:
                    self.armed, self.fired = None, True
                    raise KeyboardInterrupt
            return step(trainer, frames)

        monkeypatch.setattr(Trainer, "_step", interrupting)

    def __call__(self, label, row) -> None:
        if label == self.stage == "autoencoder" and row.epoch == self.epoch and not self.fired:
            self.armed = 0


def _config(reg: str, encoder: str) -> IdentifyConfig:
    train = TrainSettings(epochs=6, batch_size=64, eval_every=1)
    return IdentifyConfig(reg=reg, encoder=encoder, seed=3, warmup_epochs=3, train=train)


_REFERENCES: dict = {}


def _reference(recording, reg, encoder):
    """An uninterrupted run without checkpoints (one per configuration)."""
    if (reg, encoder) not in _REFERENCES:
        _REFERENCES[reg, encoder] = identify(
            kinid.load_robot(ROBOT), recording, _config(reg, encoder)
        )
    return _REFERENCES[reg, encoder]


# --- atomic writes ----------------------------------------------------------------------------


def test_a_failed_save_before_the_rename_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / CHECKPOINT_FILE
    atomic_write(path, lambda handle: torch.save({"epoch": 1, "x": torch.arange(3)}, handle))

    def crash(*args):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(WriteError, match=r"checkpoint.pt: cannot write it: disk gone"):
        atomic_write(path, lambda handle: torch.save({"epoch": 2, "x": torch.zeros(3)}, handle))
    monkeypatch.undo()
    state = torch.load(path, weights_only=True)
    assert state["epoch"] == 1 and torch.equal(state["x"], torch.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == [CHECKPOINT_FILE]  # no temp left


@pytest.mark.slow  # a subprocess that dies
def test_a_process_killed_between_write_and_rename_leaves_the_old_checkpoint(tmp_path):
    path = tmp_path / CHECKPOINT_FILE
    atomic_write(path, lambda handle: torch.save({"epoch": 1}, handle))
    code = (
        "import os, sys, torch\n"
        "from kinid.atomic import atomic_write\n"
        "os.replace = lambda *a: os._exit(3)  # the process dies right before the rename\n"
        "atomic_write(sys.argv[1], lambda h: torch.save({'epoch': 2}, h))\n"
    )
    done = subprocess.run([sys.executable, "-c", code, str(path)], check=False)
    assert done.returncode == 3
    assert torch.load(path, weights_only=True) == {"epoch": 1}
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != CHECKPOINT_FILE]
    assert len(leftovers) == 1 and leftovers[0].startswith(f".{CHECKPOINT_FILE}.")
    assert torch.load(tmp_path / leftovers[0], weights_only=True) == {"epoch": 2}  # complete


# --- resuming in-process ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("reg", "encoder", "stage", "every", "saved"),
    [
        ("ae", "mlp", "autoencoder", 0.0, "autoencoder epoch 3"),
        ("vae", "mlp", "autoencoder", 0.0, "autoencoder epoch 3"),  # samples: torch's global RNG
        ("ica", "direct", "autoencoder", 0.0, "autoencoder epoch 3"),
        ("ae", "mlp", "warm-up", 0.0, "after the prepare stage"),  # stages are atomic
        ("ae", "mlp", "autoencoder", 1e9, "after the initial guess stage"),  # 30 s not yet up
    ],
)
def test_a_run_interrupted_mid_epoch_resumes_bit_identical(
    recording, tmp_path, monkeypatch, reg, encoder, stage, every, saved
):
    reference = _reference(recording, reg, encoder)
    out = tmp_path / "run"
    interrupt = _Interrupt(monkeypatch, stage, 3 if stage == "autoencoder" else 1)
    checkpoint = Checkpointer(out, inputs={"note": "test"}, every=every)
    with pytest.raises(KeyboardInterrupt):
        identify(
            kinid.load_robot(ROBOT),
            recording,
            _config(reg, encoder),
            progress=interrupt,
            checkpoint=checkpoint,
        )
    monkeypatch.undo()
    assert interrupt.fired
    assert sorted(p.name for p in out.iterdir()) == [CHECKPOINT_FILE, INPUTS_FILE]
    resumed_from = Checkpointer.open(out)
    assert resumed_from.saved == saved
    assert resumed_from.inputs["note"] == "test"
    config = resumed_from.config()
    assert config.as_dict() == _config(reg, encoder).resolved().as_dict()
    run = identify(kinid.load_robot(ROBOT), recording, config, checkpoint=resumed_from)
    _assert_same_run(run, reference)


def test_a_run_stopped_in_a_late_stage_resumes_with_every_result_and_attribute(recording, tmp_path):
    """Refinement, gauge and a stage's plain attribute changes come back from the checkpoint."""

    class Widen:
        name = "widen"
        rerun_on_resume = False

        def run(self, run):  # a plain (non-tensor) attribute, as the gauge stage changes
            run.model.joint("knee_flexion").range = (-1.0, 2.5)

    stages = (*DEFAULT_STAGES[:-1], Widen(), StopOnce(), DEFAULT_STAGES[-1])
    config = _config("ae", "mlp")
    reference = identify(kinid.load_robot(ROBOT), recording, config, stages=stages)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        identify(
            kinid.load_robot(ROBOT),
            recording,
            config,
            stages=stages,
            checkpoint=Checkpointer(out, every=0),
        )
    checkpoint = Checkpointer.open(out)
    assert checkpoint.saved == "after the widen stage"
    run = identify(kinid.load_robot(ROBOT), recording, config, stages=stages, checkpoint=checkpoint)
    assert run.model.joint("knee_flexion").range == (-1.0, 2.5)
    assert run.refinement is not None and run.report["refinement"] == reference.report["refinement"]
    assert run.report["gauge"] == reference.report["gauge"]
    _assert_same_run(run, reference)


def _flat(value, prefix=""):
    """A nested state as ``{path: leaf}``."""
    if isinstance(value, dict):
        return {
            k: v for key, item in value.items() for k, v in _flat(item, f"{prefix}/{key}").items()
        }
    if isinstance(value, (list, tuple)):
        return {
            k: v for i, item in enumerate(value) for k, v in _flat(item, f"{prefix}/{i}").items()
        }
    return {prefix: value}


def _snapshot(trainer, loop_state) -> dict:
    """A deep copy of the loop state plus the modules and the batch-order generator."""
    state = {
        "loop": loop_state,
        "modules": trainer.modules.state_dict(),
        "generator": trainer.generator.get_state(),
    }
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def _assert_same_state(a: dict, b: dict) -> None:
    fa, fb = _flat(a), _flat(b)
    assert fa.keys() == fb.keys()
    for key in fa:
        if key.endswith(("/elapsed", "/last_eval", "/time_s")):
            continue  # wall time
        if isinstance(fa[key], torch.Tensor):
            assert torch.equal(fa[key], fb[key]), key
        else:
            assert fa[key] == fb[key], key


def test_the_training_loop_resumed_at_an_epoch_ends_in_the_same_state(recording):
    """Everything the loop carries (Adam, best and last good states, back-off, history)."""

    def trainer():
        config = IdentifyConfig(
            seed=2, warmup_epochs=0, refine=False, init="file", train=TrainSettings(epochs=0)
        )
        run = identify(kinid.load_robot(ROBOT), recording, config)
        # a learning rate so high that the validation loss is best early, then worse
        settings = TrainSettings(epochs=8, batch_size=64, eval_every=1, lr=1e-1, geometry_lr=1e-1)
        generator = torch.Generator().manual_seed(5)
        return Trainer(
            run.chain, run.encoder, run.regularizer, run.dataset, run.geometry, settings, generator
        )

    first = trainer()
    states = []
    outcome = first.run(checkpoint=lambda state: states.append(_snapshot(first, state())))
    assert [s["loop"]["epoch"] for s in states] == list(range(1, 9))
    assert outcome.best_epoch < 5  # the scenario: the best state comes before the resume point
    middle = states[4]  # after epoch 5: the best state is in the checkpoint, not the modules
    second = trainer()
    second.modules.load_state_dict(middle["modules"])
    second.generator.set_state(middle["generator"])
    last = []
    resumed = second.run(
        checkpoint=lambda state: last.append(_snapshot(second, state())), resume=middle["loop"]
    )
    assert [s["loop"]["epoch"] for s in last] == [6, 7, 8]
    _assert_same_state(last[-1], states[-1])
    assert resumed.best_epoch == outcome.best_epoch
    for key, value in first.modules.state_dict().items():  # the best state, restored
        assert torch.equal(value, second.modules.state_dict()[key]), key


class _NanAt(Regularizer):
    """The plain autoencoder whose loss is NaN at one training step (counted from 1)."""

    name = "nan-at"

    def __init__(self, step: int) -> None:
        super().__init__(1.0)
        self.at, self.calls = step, 0

    def penalty(self, latent, context):
        self.calls += 1
        return latent.mean.sum() * (math.nan if self.calls == self.at else 0.0)


def test_a_backoff_restores_a_copy_of_the_last_good_state(recording):
    """After a back-off the optimizer must not share (and update) the kept good state."""
    config = IdentifyConfig(seed=2, warmup_epochs=0, train=TrainSettings(epochs=0))
    run = identify(kinid.load_robot(ROBOT), recording, config)
    settings = TrainSettings(epochs=6, batch_size=64, eval_every=4)
    regularizer = _NanAt(4 * 5 + 2)  # in epoch 5, after the evaluation of epoch 4
    trainer = Trainer(
        run.chain,
        run.encoder,
        regularizer,
        run.dataset,
        run.geometry,
        settings,
        torch.Generator().manual_seed(0),
    )
    states = []
    outcome = trainer.run(checkpoint=lambda state: states.append(_snapshot(trainer, state())))
    assert outcome.backoffs == 1 and states[4]["loop"]["backoff"] == 0.5
    kept = states[3]["loop"]["good_optimizer"]  # taken at the evaluation of epoch 4
    _assert_same_state(states[4]["loop"]["good_optimizer"], kept)  # still intact after epoch 5


def test_resuming_with_another_configuration_is_refused(recording, tmp_path, monkeypatch):
    out = tmp_path / "run"
    monkeypatch.setattr(
        AutoencoderStage, "run", lambda self, run: (_ for _ in ()).throw(KeyboardInterrupt)
    )
    with pytest.raises(KeyboardInterrupt):
        identify(
            kinid.load_robot(ROBOT),
            recording,
            _config("ae", "mlp"),
            checkpoint=Checkpointer(out),
        )
    monkeypatch.undo()
    other = dataclasses.replace(_config("ae", "mlp"), seed=9)
    with pytest.raises(CheckpointError, match=r"run: the configuration differs .*seed: 3 → 9"):
        identify(kinid.load_robot(ROBOT), recording, other, checkpoint=Checkpointer.open(out))


# --- the command line -------------------------------------------------------------------------


def _invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    result = _invoke("simulate", "--robot", ROBOT, "--out", out, "--frames", FRAMES)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def reference_dir(sim, tmp_path_factory):
    """An uninterrupted ``kinid identify`` (in this process)."""
    out = tmp_path_factory.mktemp("ref") / "out"
    result = _invoke("identify", "--robot", ROBOT, "--data", sim / "data.npz", "--out", out,
                     *CLI_ARGS, "-q")  # fmt: skip
    assert result.exit_code == 0, result.output
    return out


def _assert_same_outputs(a: Path, b: Path) -> None:
    """Same report.json joints and metrics (exactly) and the same angles.csv bytes."""
    ra, rb = (json.loads((d / "report.json").read_text()) for d in (a, b))
    assert ra["joints"] == rb["joints"]
    assert ra["metrics"] == rb["metrics"]
    assert ra["training"] == rb["training"]
    assert (a / "angles.csv").read_bytes() == (b / "angles.csv").read_bytes()
    assert sorted(p.name for p in b.iterdir()) == sorted(OUTPUT_FILES)  # checkpoint removed


def _label(out: Path) -> str | None:
    try:
        return torch.load(out / CHECKPOINT_FILE, weights_only=True)["label"]
    except (FileNotFoundError, EOFError, RuntimeError):
        return None


@pytest.mark.slow  # a subprocess killed mid-run
def test_sigkill_mid_epoch_then_resume_gives_the_uninterrupted_outputs(
    sim, reference_dir, tmp_path
):
    out = tmp_path / "out"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "kinid", "identify", "--robot", str(ROBOT),
               "--data", str(sim / "data.npz"), "--out", str(out), *CLI_ARGS, "-q"]  # fmt: skip
    process = subprocess.Popen(command, env=env, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    label = None
    while time.monotonic() < deadline and process.poll() is None:
        label = _label(out)
        if (
            label is not None
            and label.startswith("autoencoder epoch")
            and label != ("autoencoder epoch 1")
        ):
            break
        time.sleep(0.01)
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    process.stderr.close()
    assert process.returncode == -signal.SIGKILL
    assert not (out / "report.json").exists()
    label = _label(out)
    assert label is not None and label.startswith("autoencoder epoch"), label
    # a default --out next to it refuses the directory and says how to resume it
    again = _invoke("identify", "--robot", ROBOT, "--data", sim / "data.npz", "--out", out, "-q")
    assert again.exit_code != 0
    assert f"kinid identify --resume {out}" in again.output and "--force" in again.output
    resumed = _invoke("identify", "--resume", out, "-q")  # in this process, as the reference
    assert resumed.exit_code == 0, resumed.output
    _assert_same_outputs(reference_dir, out)


@pytest.fixture
def interrupted(sim, tmp_path, monkeypatch):
    """A ``kinid identify`` stopped by Ctrl-C in the autoencoder's second epoch: (dir, result)."""
    out = tmp_path / "out"
    calls = {"armed": False, "steps": 0}
    stage_run, step = AutoencoderStage.run, Trainer._step

    def armed(self, run):
        calls["armed"] = True
        return stage_run(self, run)

    def interrupting(trainer, frames):
        if calls["armed"]:
            calls["steps"] += 1
            if calls["steps"] == 8:  # the third batch of the second epoch
                raise KeyboardInterrupt
        return step(trainer, frames)

    monkeypatch.setattr(AutoencoderStage, "run", armed)
    monkeypatch.setattr(Trainer, "_step", interrupting)
    result = _invoke("identify", "--robot", ROBOT, "--data", sim / "data.npz", "--out", out,
                     *CLI_ARGS, "-q")  # fmt: skip
    monkeypatch.undo()
    return out, result


def test_ctrl_c_leaves_a_resumable_directory_and_says_how_to_resume(interrupted, reference_dir):
    out, result = interrupted
    assert result.exit_code == 130, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert lines[0].endswith(f"continue with: kinid identify --resume {out}"), lines[0]
    assert "autoencoder epoch 1" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == [CHECKPOINT_FILE, INPUTS_FILE]
    stored = json.loads((out / INPUTS_FILE).read_text())
    assert stored["inputs"]["data_abs"].endswith("data.npz")
    assert stored["config"]["seed"] == 4 and stored["config"]["train"]["epochs"] == 12
    # options that agree with the stored ones are accepted
    resumed = _invoke("identify", "--resume", out, "--epochs", "12", "--seed", "4", "-q")
    assert resumed.exit_code == 0, resumed.output
    _assert_same_outputs(reference_dir, out)


def _one_line_error(result) -> str:
    assert result.exit_code != 0, result.output
    assert isinstance(result.exception, SystemExit), result.exception
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error:"), result.output
    return lines[0]


def test_resume_refuses_contradicting_options(interrupted, tmp_path):
    out, _ = interrupted
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    cases = {
        ("--epochs", "7"): ["--epochs 7 contradicts", str(out), "started with 12"],
        ("--reg", "vae"): ["--reg vae contradicts", "started with ae"],
        ("--robot", tmp_path / "other.urdf"): ["--robot", "contradicts"],
        ("--force",): ["--force", "cannot be combined"],
        ("--out", tmp_path / "elsewhere"): ["--out", "contradicts --resume"],
    }
    for extra, fragments in cases.items():
        line = _one_line_error(_invoke("identify", "--resume", out, *extra))
        for fragment in fragments:
            assert fragment in line, (fragment, line)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # still resumable


def test_resume_refuses_changed_inputs_and_bad_directories(interrupted, reference_dir, tmp_path):
    out, _ = interrupted
    changed = tmp_path / "changed"
    shutil.copytree(out, changed)
    stored = json.loads((changed / INPUTS_FILE).read_text())
    stored["inputs"]["digests"]["data"] = "0" * 64  # as if data.npz was rewritten since
    (changed / INPUTS_FILE).write_text(json.dumps(stored))
    line = _one_line_error(_invoke("identify", "--resume", changed))
    assert "data file" in line and "changed since the run started" in line
    (tmp_path / "empty").mkdir()
    corrupt = tmp_path / "corrupt"
    shutil.copytree(out, corrupt)
    (corrupt / CHECKPOINT_FILE).write_bytes(b"not a checkpoint")
    cases = {
        tmp_path / "missing": "no such run directory",
        tmp_path / "empty": f"no {CHECKPOINT_FILE}",
        reference_dir: "the run is finished",
        corrupt: "cannot read the checkpoint",
    }
    for directory, fragment in cases.items():
        line = _one_line_error(_invoke("identify", "--resume", directory))
        assert str(directory) in line and fragment in line, line
        with pytest.raises(CheckpointError, match=fragment) as info:
            Checkpointer.open(directory)
        assert info.value.path == directory
    line = _one_line_error(_invoke("identify", "--epochs", "2"))
    assert "--robot" in line and "--resume" in line


def test_an_error_after_the_first_checkpoint_leaves_no_directory(sim, tmp_path, monkeypatch):
    """Bad input found in a later stage: the directory the run had created is removed."""
    out = tmp_path / "out"

    def bad(self, run):
        assert (out / CHECKPOINT_FILE).is_file()
        raise kinid.DataError("something only a later stage can see", path="data.npz")

    monkeypatch.setattr(InitialGuessStage, "run", bad)
    result = _invoke("identify", "--robot", ROBOT, "--data", sim / "data.npz", "--out", out, "-q")
    assert "something only a later stage can see" in _one_line_error(result)
    assert list(tmp_path.iterdir()) == []
