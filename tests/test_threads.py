"""torch's threads: passive OpenMP waiting, no more threads than the process's cores."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch
from click.testing import CliRunner

from kinid import threads
from kinid.cli.main import cli
from kinid.errors import ConfigError


def _python(code: str, **env: str) -> str:
    environment = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY",)}
    environment.pop(threads.THREADS_ENV, None)
    environment.update(env)
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=environment, check=True
    )
    return result.stdout.strip()


def test_importing_kinid_makes_openmp_wait_passively_before_torch_loads():
    code = "import kinid, os, sys; print(os.environ['OMP_WAIT_POLICY'])"
    assert _python(code) == "PASSIVE"


def test_a_wait_policy_the_user_set_is_kept():
    code = "import kinid, os; print(os.environ['OMP_WAIT_POLICY'])"
    assert _python(code, OMP_WAIT_POLICY="ACTIVE") == "ACTIVE"


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs CPU affinity (Linux)")
def test_the_available_cores_are_the_processs_affinity():
    code = (
        "import os; os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})\n"
        "from kinid.threads import available_cores\n"
        "print(available_cores())"
    )
    assert _python(code) == "1"


def test_the_default_is_one_thread_whatever_torch_starts_with():
    code = (
        "import torch; torch.set_num_threads(4)\n"
        "from kinid.threads import configure_threads\n"
        "print(configure_threads(), torch.get_num_threads())"
    )
    assert _python(code) == "1 1"


def test_the_default_is_capped_at_the_available_cores(monkeypatch):
    before = torch.get_num_threads()
    monkeypatch.setattr(threads, "DEFAULT_THREADS", 8)
    monkeypatch.setattr(threads, "available_cores", lambda: 3)
    try:
        assert threads.configure_threads() == 3
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)


def test_kinid_threads_sets_the_count():
    code = "from kinid.threads import configure_threads; print(configure_threads())"
    assert _python(code, KINID_THREADS="3") == "3"


@pytest.mark.parametrize("value", ["0", "two", "-1"])
def test_a_bad_kinid_threads_is_refused(monkeypatch, value):
    monkeypatch.setenv(threads.THREADS_ENV, value)
    with pytest.raises(ConfigError, match="KINID_THREADS"):
        threads.configure_threads()


def test_a_bad_kinid_threads_is_one_line_on_the_command_line(monkeypatch):
    monkeypatch.setenv(threads.THREADS_ENV, "many")
    result = CliRunner().invoke(cli, ["plugins"])
    assert result.exit_code == 1
    assert "KINID_THREADS='many'" in result.output


def test_an_explicit_count_is_set_and_returned():
    before = torch.get_num_threads()
    try:
        assert threads.configure_threads(2) == 2
        assert torch.get_num_threads() == 2
        with pytest.raises(ConfigError, match="positive"):
            threads.configure_threads(0)
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize(
    ("text", "expected"),
    [("150000 100000", 1.5), ("max 100000", None), ("garbage", None), ("400000 100000", 4.0)],
)
def test_a_cgroup_cpu_quota_is_read(tmp_path, monkeypatch, text, expected):
    path = tmp_path / "cpu.max"
    path.write_text(text + "\n")
    monkeypatch.setattr(threads, "_CGROUP_CPU_MAX", path)
    assert threads._cgroup_quota() == expected


def test_a_fractional_quota_rounds_down_but_leaves_one_core(tmp_path, monkeypatch):
    path = tmp_path / "cpu.max"
    path.write_text("50000 100000\n")
    monkeypatch.setattr(threads, "_CGROUP_CPU_MAX", path)
    assert threads.available_cores() == 1
    monkeypatch.setattr(threads, "_CGROUP_CPU_MAX", tmp_path / "absent")
    assert threads.available_cores() == len(os.sched_getaffinity(0))


_FAKE_TORCH = (
    "n = [4]\ndef get_num_threads():\n    return n[0]\ndef set_num_threads(k):\n    n[0] = k\n"
)


def test_the_count_is_set_when_torch_is_first_imported(tmp_path, monkeypatch):
    (tmp_path / "fake_torch_threads.py").write_text(_FAKE_TORCH)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "fake_torch_threads", raising=False)
    try:
        assert threads.configure_threads_on_import(3, module="fake_torch_threads") == 3
        assert threads.configure_threads_on_import(2, module="fake_torch_threads") == 2
        assert "fake_torch_threads" not in sys.modules
        import fake_torch_threads

        assert fake_torch_threads.n == [2]  # the latest count, set once the module had run
        assert type(fake_torch_threads.__loader__).__name__ == "SourceFileLoader"
        assert not any(isinstance(f, threads._SetThreadsOnImport) for f in sys.meta_path)
        threads.configure_threads_on_import(5, module="fake_torch_threads")  # loaded: at once
        assert fake_torch_threads.n == [5]
    finally:
        sys.modules.pop("fake_torch_threads", None)
        sys.meta_path[:] = [
            f for f in sys.meta_path if not isinstance(f, threads._SetThreadsOnImport)
        ]


@pytest.mark.slow  # imports torch in a fresh interpreter
def test_torch_imported_after_a_light_command_gets_the_command_lines_count():
    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from kinid.cli.main import cli\n"
        "assert CliRunner().invoke(cli, ['plugins']).exit_code == 0\n"
        "assert 'torch' not in sys.modules\n"
        "import torch\n"
        "print(torch.get_num_threads())"
    )
    assert _python(code, KINID_THREADS="3") == "3"
