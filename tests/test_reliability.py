"""Adversarial inputs end in one clear line, never a traceback, a hang or a stray file."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import kinid
from kinid.cli.main import cli
from kinid.errors import ConfigError

REPO = Path(__file__).parents[1]


def one_error_line(result) -> str:
    assert result.exit_code != 0, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert lines and lines[-1].startswith("Error:"), result.output
    return lines[-1]


# Ctrl-C arrives while the command line's imports run, or while torch loads (a second) inside a
# command: a finder raises it there, so the test does not depend on timing
def _interrupt_at(module: str) -> str:
    return (
        "import sys\n"
        "class Interrupt:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        f"        if name == {module!r}:\n"
        "            raise KeyboardInterrupt\n"
        "sys.meta_path.insert(0, Interrupt())\n"
    )


def test_ctrl_c_while_importing_exits_quietly(tmp_path: Path) -> None:
    script = tmp_path / "interrupt.py"
    script.write_text(
        _interrupt_at("kinid.version") + "sys.argv[0] = 'kinid'\nfrom kinid.cli.main import cli\n"
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and "kinid: interrupted" in done.stderr


def test_ctrl_c_while_a_command_loads_torch_exits_quietly(tmp_path: Path) -> None:
    script = tmp_path / "interrupt.py"
    model = REPO / "models" / "knee_1dof.urdf"
    script.write_text(
        _interrupt_at("torch")
        + "sys.argv[0] = 'kinid'\nfrom kinid.cli.main import cli\n"
        + f"cli(['convert', {str(model)!r}, {str(tmp_path / 'knee.xml')!r}])\n"
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and "kinid: interrupted" in done.stderr


@pytest.mark.parametrize(
    ("module", "code"),
    [("kinid.version", "from kinid.cli.main import cli"), ("torch", "kinid.KinematicModel")],
)
def test_a_program_importing_kinid_keeps_its_keyboard_interrupt(
    tmp_path: Path, module: str, code: str
) -> None:
    script = tmp_path / "interrupt.py"
    script.write_text(
        _interrupt_at(module)
        + f"import kinid\ntry:\n    {code}\nexcept KeyboardInterrupt:\n    print('caught')\n"
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=REPO)
    assert done.stdout.strip() == "caught", done.stderr


def _static_recording(tmp_path: Path) -> Path:
    pose = np.tile(np.eye(4), (20, 1, 1))
    moved = pose.copy()
    moved[:, 2, 3] = 0.1
    path = tmp_path / "zero.npz"
    np.savez(path, a=pose, b=moved)
    return path


def test_a_model_without_joint_coordinates_is_refused_before_training(tmp_path: Path) -> None:
    model = tmp_path / "zero.urdf"
    model.write_text(
        '<robot name="z"><link name="a"/><link name="b"/><joint name="f" type="fixed">'
        '<parent link="a"/><child link="b"/><origin xyz="0 0 0.1"/></joint></robot>'
    )
    out = tmp_path / "run"
    result = CliRunner().invoke(
        cli,
        [
            "identify",
            "--robot",
            str(model),
            "--data",
            str(_static_recording(tmp_path)),
            "--out",
            str(out),
            "--epochs",
            "1",
        ],
    )
    assert "no joint coordinates" in one_error_line(result)
    assert not out.exists()


def test_huge_encoder_is_refused_before_allocating() -> None:
    from kinid.plugins.manager import encoders

    model = kinid.load_robot(REPO / "models" / "hand.urdf")
    recording = kinid.read_recording(REPO / "models" / "hand_demo.npz")
    config = kinid.IdentifyConfig(
        train=kinid.TrainSettings(epochs=1),
        refine=False,
        explore=False,
        encoder_options={"hidden": "100000000,100000000"},
    )
    assert encoders().get("mlp")
    with pytest.raises(ConfigError, match=r"hidden=100000000,100000000 makes .* parameters"):
        kinid.identify(model, recording, config)


@pytest.mark.parametrize("delimiter", [";", "\t"])
def test_spreadsheet_csv_delimiters(tmp_path: Path, delimiter: str) -> None:
    header = ["time"] + [f"hand.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
    rows = [
        ["0", "1,5", "2", "3", "1", "0", "0", "0"],
        ["0,1", "1,25", "2", "3", "1", "0", "0", "0"],
    ]
    if delimiter == "\t":
        rows = [[c.replace(",", ".") for c in row] for row in rows]
    path = tmp_path / "sheet.csv"
    path.write_text("\n".join(delimiter.join(r) for r in [header, *rows]) + "\n")
    recording = kinid.read_recording(path)
    assert recording.bodies == ["hand"]
    np.testing.assert_allclose(recording.poses["hand"][:, 0, 3], [1.5, 1.25])
    np.testing.assert_allclose(recording.time, [0.0, 0.1])


def test_a_bad_csv_header_is_a_short_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    names = ";".join(f"marker number {k}.x" for k in range(60))
    path.write_text("time|" + names + "\n0|1\n")
    result = CliRunner().invoke(cli, ["data", str(path)])
    assert len(one_error_line(result)) < 400


def test_include_bomb_is_refused_at_once(tmp_path: Path) -> None:
    """21 levels, each file including the next twice: refused at the second include."""
    levels = 21
    for k in range(levels):
        inner = f'<include file="l{k + 1}.xml"/>' * 2 if k < levels - 1 else '<geom size="0.1"/>'
        (tmp_path / f"l{k}.xml").write_text(f"<mujoco>{inner}</mujoco>")
    main = tmp_path / "bomb.xml"
    main.write_text(
        '<mujoco><worldbody><body name="b"><include file="l0.xml"/></body></worldbody></mujoco>'
    )
    with pytest.raises(kinid.ModelStructureError, match="included a second time"):
        kinid.load_robot(main)


# --- output directories ---------------------------------------------------------------------


def simulate(out, *extra):
    frames = [] if "--frames" in extra else ["--frames", "20"]
    args = ["simulate", "--robot", str(REPO / "models" / "knee_1dof.urdf"), *frames]
    return CliRunner().invoke(cli, [*args, "--out", str(out), *extra])


@pytest.mark.parametrize("command", ["simulate", "identify"])
def test_out_below_a_file_is_one_line(tmp_path: Path, command: str) -> None:
    (tmp_path / "afile").write_text("mine")
    if command == "simulate":
        result = simulate(tmp_path / "afile" / "sub")
    else:
        data = _static_recording(tmp_path)
        result = CliRunner().invoke(
            cli,
            [
                "identify",
                "--robot",
                str(REPO / "models" / "knee_1dof.urdf"),
                "--data",
                str(data),
                "--out",
                str(tmp_path / "afile" / "sub"),
            ],
        )
    assert "afile is a file" in one_error_line(result)
    assert (tmp_path / "afile").read_text() == "mine"


def test_a_symlinked_out_stays_a_symlink(tmp_path: Path) -> None:
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    assert simulate(link).exit_code == 0
    assert link.is_symlink() and (target / "data.npz").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]  # nothing left over
    assert simulate(link, "--force").exit_code == 0
    assert link.is_symlink() and sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]


def test_force_never_deletes_the_runs_own_inputs(tmp_path: Path) -> None:
    robot = tmp_path / "robot.urdf"
    robot.write_text((REPO / "models" / "knee_1dof.urdf").read_text())
    result = CliRunner().invoke(
        cli,
        ["simulate", "--robot", str(robot), "--frames", "20", "--out", str(tmp_path), "--force"],
    )
    assert "would delete the run's own input(s)" in one_error_line(result)
    assert robot.is_file()
    data = _static_recording(tmp_path)
    result = CliRunner().invoke(
        cli,
        ["identify", "--robot", str(robot), "--data", str(data), "--out", str(tmp_path), "--force"],
    )
    assert "robot.urdf" in one_error_line(result) and data.is_file() and robot.is_file()


@pytest.mark.parametrize("umask", [0o022, 0o002])
def test_outputs_follow_the_umask(tmp_path: Path, umask: int) -> None:
    old = os.umask(umask)
    try:
        assert simulate(tmp_path / "run").exit_code == 0
    finally:
        os.umask(old)
    assert (tmp_path / "run").stat().st_mode & 0o777 == 0o777 & ~umask
    for path in (tmp_path / "run").iterdir():
        assert path.stat().st_mode & 0o777 == 0o666 & ~umask, path.name


def test_out_dot_is_filled_in_place(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "old.txt").write_text("old")
    assert simulate(".").exit_code != 0  # not empty, no --force
    assert simulate(".", "--force").exit_code == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "data.npz" in names and "old.txt" not in names
    assert not [n for n in names if n.startswith(".")]


def test_a_directory_that_cannot_be_renamed_is_filled_in_place(tmp_path: Path, monkeypatch) -> None:
    """A mount point (a Docker volume) refuses the rename with EBUSY: filled file by file."""
    import errno

    import kinid.atomic as atomic

    out = tmp_path / "volume"
    out.mkdir()
    (out / "stale.txt").write_text("stale")
    real = os.replace

    def busy(src, dst):
        if Path(src) == out:
            raise OSError(errno.EBUSY, "Device or resource busy", str(src))
        return real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", busy)
    assert simulate(out, "--force").exit_code == 0
    names = sorted(p.name for p in out.iterdir())
    assert "truth.json" in names and "stale.txt" not in names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["volume"]


# --- bounded reads ----------------------------------------------------------------------------


def data_error(args) -> str:
    return one_error_line(CliRunner().invoke(cli, ["data", *args]))


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".npy", ".c3d"])
def test_a_huge_file_is_refused_by_its_size(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"huge{suffix}"
    with path.open("wb") as handle:  # sparse: 2 GiB on paper, nothing on disk
        handle.truncate(2 * 2**30)
    line = data_error([str(path), "--allow-pickle"] if suffix == ".npy" else [str(path)])
    assert "2,048 MiB, over the 512 MiB limit" in line


def test_a_device_is_refused(tmp_path: Path) -> None:
    assert "is a device" in data_error(["/dev/zero", "--format", "csv"])


def test_an_npz_that_inflates_past_the_limit(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("KINID_MAX_INPUT_MB", "1")
    path = tmp_path / "bomb.npz"
    np.savez_compressed(path, hand=np.zeros((20_000, 4, 4)))  # 2.5 MB of zeros, 10 kB on disk
    assert path.stat().st_size < 100_000
    assert "the archive inflates to 2 MiB, over the 1 MiB limit" in data_error([str(path)])


def test_an_npz_header_claiming_more_than_it_holds(tmp_path: Path) -> None:
    import io
    import zipfile

    member = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": (4_000_000_000_000, 4, 4)}
    np.lib.format.write_array_header_2_0(member, header)
    member.write(b"\0" * 128)
    path = tmp_path / "liar.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("hand.npy", member.getvalue())
    line = data_error([str(path)])
    assert "member 'hand.npy' declares an array of" in line and "limit" in line


# --- full and read-only disks (fault injection: a real full disk needs root) -----------------


def _enospc_after(monkeypatch, module, name: str, calls: int, error: BaseException) -> None:
    """Make ``module.name`` raise ``error`` from its ``calls``-th call on (writing part first)."""
    real = getattr(module, name)
    count = {"n": 0}

    def failing(*args, **kwargs):
        count["n"] += 1
        if count["n"] >= calls:
            handle = args[1] if len(args) > 1 else None
            if hasattr(handle, "write"):
                handle.write(b"partial")
            raise error
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, failing)


def test_full_disk_while_writing_outputs_is_one_line_and_leaves_nothing(
    tmp_path: Path, monkeypatch
) -> None:
    import errno

    import numpy

    out = tmp_path / "sim"
    _enospc_after(
        monkeypatch,
        numpy.lib.format,
        "write_array",
        1,
        OSError(errno.ENOSPC, "No space left on device"),
    )
    line = one_error_line(simulate(out))
    assert "data.npz: cannot write the file: No space left on device;" in line and "free" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no run, no stray staging


def test_full_disk_at_a_checkpoint_keeps_the_previous_one_resumable(
    tmp_path: Path, monkeypatch
) -> None:
    import torch

    assert simulate(tmp_path / "sim", "--frames", "300").exit_code == 0
    run = tmp_path / "run"
    args = [
        "identify",
        "--robot",
        str(tmp_path / "sim" / "start.urdf"),
        "--data",
        str(tmp_path / "sim" / "data.npz"),
        "--out",
        str(run),
        "--epochs",
        "2",
        "--no-explore",
        "--quiet",
    ]
    failure = RuntimeError(
        "[enforce fail at inline_container.cc:664] . PytorchStreamWriter failed writing file "
        "data/0: file write failed"
    )
    with monkeypatch.context() as patch:
        _enospc_after(patch, torch, "save", 2, failure)  # the first checkpoint is written
        line = one_error_line(CliRunner().invoke(cli, args))
    assert "checkpoint.pt: cannot write it: the write failed;" in line
    assert "the file needed more than the" in line
    assert not [p.name for p in run.iterdir() if p.name.endswith(".tmp")]
    resumed = CliRunner().invoke(cli, ["identify", "--resume", str(run), "--quiet"])
    assert resumed.exit_code == 0, resumed.output
    assert (run / "report.json").is_file()


def test_read_only_file_system_is_one_line(tmp_path: Path, monkeypatch) -> None:
    import errno
    import tempfile

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(tmp_path))

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    result = CliRunner().invoke(
        cli, ["convert", str(REPO / "models" / "knee_1dof.urdf"), str(tmp_path / "k.xml")]
    )
    assert "Read-only file system" in one_error_line(result)
    result = simulate(tmp_path / "sim")
    assert "Read-only file system" in one_error_line(result)
    assert not list(tmp_path.iterdir())


# --- kinid plot -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    """A small identify run started from a relative --robot in another working directory."""
    base = tmp_path_factory.mktemp("plotrun")
    sim = base / "sim"
    args = ["simulate", "--robot", str(REPO / "models" / "knee_1dof.urdf"), "--frames", "300"]
    assert CliRunner().invoke(cli, [*args, "--out", str(sim)]).exit_code == 0
    old = Path.cwd()
    os.chdir(base)
    try:
        result = CliRunner().invoke(
            cli,
            [
                "identify",
                "--robot",
                "sim/start.urdf",
                "--data",
                "sim/data.npz",
                "--out",
                "run",
                "--epochs",
                "2",
                "--no-refine",
                "--no-explore",
                "--quiet",
            ],
        )
    finally:
        os.chdir(old)
    assert result.exit_code == 0, result.output
    return base / "run"


def test_plot_finds_the_inputs_from_any_directory(
    finished_run: Path, tmp_path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)  # not where the run was started
    (finished_run / "axes.png").unlink()
    result = CliRunner().invoke(cli, ["plot", str(finished_run)])
    assert result.exit_code == 0, result.output
    assert (finished_run / "axes.png").is_file()


@pytest.mark.parametrize("damage", ["empty", "truncated", "no_model"])
def test_plot_refuses_a_damaged_report_in_one_line(
    finished_run: Path, tmp_path: Path, damage: str
) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    text = (run / "report.json").read_text()
    damaged = {"empty": "", "truncated": text[: len(text) // 2], "no_model": "{}"}[damage]
    (run / "report.json").write_text(damaged)
    assert "report.json: is damaged" in one_error_line(CliRunner().invoke(cli, ["plot", str(run)]))


# --- progress on long stages ------------------------------------------------------------------


@pytest.mark.slow  # moved out of the fast suite: its CPU budget
def test_a_silent_stage_names_itself_and_keeps_saying_it_works(capsys, monkeypatch) -> None:
    import time

    from kinid.cli.progress import Progress

    monkeypatch.setattr(Progress, "FIRST_BEAT_S", 0.3)
    monkeypatch.setattr(Progress, "HEARTBEAT_S", 1.0)
    progress = Progress(total=3, quiet=False)
    progress.started("initial guess")
    time.sleep(3.5)
    progress.refine(1, 10.0)  # a stage with its own line: no heartbeat over it
    time.sleep(1.5)
    progress.finish()
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    beats = [line for line in lines if line.startswith("initial guess")]
    assert beats[0].startswith("initial guess ... ") and "still working" in beats[1]
    assert len(beats) >= 2 and not any("still working" in line for line in lines[-1:])
    quiet = Progress(total=3, quiet=True)
    quiet.started("initial guess")
    time.sleep(0.5)
    quiet.finish()
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("name", ["ae", "ica", "vae", "smooth"])
def test_unknown_regularizer_options_are_refused(name: str) -> None:
    from kinid.plugins.manager import regularizers

    with pytest.raises(ConfigError, match=f"regularizer '{name}': unknown option 'bogus'"):
        regularizers().get(name)(None, bogus="1")
    result = CliRunner().invoke(
        cli,
        [
            "identify",
            "--robot",
            str(REPO / "models" / "hand.urdf"),
            "--data",
            str(REPO / "models" / "hand_demo.npz"),
            "--reg",
            name,
            "-R",
            "bogus=1",
            "--out",
            "/nonexistent-kinid-test/run",
        ],
    )
    assert "unknown option 'bogus'" in one_error_line(result)


# --- found in review --------------------------------------------------------------------------


def test_a_write_error_is_an_os_error_for_handlers_written_for_one(tmp_path: Path, monkeypatch):
    """grid_state.write_failure ("best effort") catches OSError: a full disk must not end a grid."""
    import errno
    import tempfile

    from kinid.atomic import WriteError
    from kinid.tools.grid_state import write_failure
    from kinid.tools.grid_tasks import GridTask

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    assert issubclass(WriteError, OSError)
    monkeypatch.setattr(tempfile, "mkstemp", full)
    task = GridTask("m.urdf", "d.npz", "ae", 0, str(tmp_path / "t"), "m")
    assert write_failure(task, "boom", "RuntimeError") is False


def test_a_leftover_old_directory_does_not_block_the_next_run(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    assert simulate(out).exit_code == 0
    (tmp_path / f".sim.old-{os.getpid()}").mkdir()  # what a kill between two renames leaves
    (tmp_path / f".sim.old-{os.getpid()}" / "x").write_text("x")
    assert simulate(out, "--force").exit_code == 0


def test_replacing_a_file_keeps_its_mode(tmp_path: Path) -> None:
    from kinid.atomic import atomic_write_text

    path = tmp_path / "private.txt"
    path.write_text("old")
    path.chmod(0o600)
    atomic_write_text(path, "new")
    assert path.read_text() == "new" and path.stat().st_mode & 0o777 == 0o600


def test_no_limit_with_an_infinite_setting(tmp_path: Path, monkeypatch) -> None:
    from kinid.recording.limits import max_input_bytes

    monkeypatch.setenv("KINID_MAX_INPUT_MB", "inf")
    assert max_input_bytes() == sys.maxsize
    assert kinid.read_recording(REPO / "models" / "hand_demo.npz").n_frames == 1500


SWAPPED_LIMITS = REPO / "tests" / "data" / "bad" / "limits_swapped.urdf"


@pytest.mark.parametrize("command", ["show", "simulate", "identify"])
def test_a_joint_whose_lower_limit_is_above_its_upper_is_one_line(tmp_path: Path, command) -> None:
    """lower above upper: show and simulate used to end in ValueError: high - low < 0."""
    out = tmp_path / "out"
    args = {
        "show": ["show", str(SWAPPED_LIMITS)],
        "simulate": ["simulate", "--robot", str(SWAPPED_LIMITS), "--out", str(out)],
        "identify": [
            "identify",
            "--robot",
            str(SWAPPED_LIMITS),
            "--data",
            str(_static_recording(tmp_path)),
            "--out",
            str(out),
        ],
    }[command]
    line = one_error_line(CliRunner().invoke(cli, args))
    for fragment in (
        "limits_swapped.urdf",
        "'elbow'",
        "lower limit 1.5 above its upper limit -1.5",
    ):
        assert fragment in line, line
    assert not out.exists()
