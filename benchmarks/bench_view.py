"""report.html and kinid view of an identified real hand run (3000 frames): size and times.

usage: python benchmarks/bench_view.py [--run RUN_DIR] [--reference-s X]

The run is a ``kinid identify`` of the real hand (``hand_init.xml`` on ``poses.npz`` of
``/work/shared/data/hand_testbench``, its defaults): ``--run`` names one made before, else the
benchmark makes one first (about 30 s, not timed). Printed: the size of its ``report.html``
and the time to build and write it (best of 5, in this process) from the loaded run, as the end
of ``kinid identify`` does, and with the run directory read first, as ``kinid report RUN
--html`` does; the time
from starting ``kinid view RUN`` to the page served (HTTP 200), best of 3; and, for
information, the same for ``kinid view hand_init.xml --data poses.npz`` (no run: it runs the
initial guess first), once. Give ``--reference-s`` (``python /work/shared/bench/machine_speed.py``,
measured in the same session) to also state them in R units (seconds / reference_s). The load
average is printed too: the machine is shared. Targets: ≤ 5 MB, ≤ 1 s to write, ≤ 3 s to serve.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "hand_testbench"
MODEL, RECORDING = DATA / "hand_init.xml", DATA / "poses.npz"


def _identify(out: Path) -> Path:
    command = [sys.executable, "-m", "kinid", "identify", "--robot", str(MODEL),
               "--data", str(RECORDING), "--out", str(out), "--quiet"]  # fmt: skip
    subprocess.run(command, check=True)
    return out


def _write_time(run: Path, out: Path) -> tuple[float, float, int, int]:
    """Best of 5: the page built and written from the loaded run (as identify writes it), and
    the same with the run directory read first (``kinid report RUN --html``)."""
    from kinid.atomic import atomic_write_text
    from kinid.view.report import load_run_dir, parts_page

    write = read_write = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        parts = load_run_dir(run)
        loaded = time.perf_counter()
        atomic_write_text(out, parts_page(parts, run))
        end = time.perf_counter()
        write, read_write = min(write, end - loaded), min(read_write, end - start)
    return write, read_write, out.stat().st_size, len(parts["angles"])


def _view_time(target: list[str], port: int) -> float:
    start = time.perf_counter()
    process = subprocess.Popen(
        [sys.executable, "-m", "kinid", "view", *target, "--no-open", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=120) as answer:
                    answer.read()
                    return time.perf_counter() - start
            except OSError:
                if process.poll() is not None or time.perf_counter() - start > 180:
                    raise RuntimeError("kinid view did not come up") from None
                time.sleep(0.02)
    finally:
        process.terminate()
        process.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a kinid identify run of the real hand")
    parser.add_argument("--reference-s", type=float, help="machine_speed.py's reference_s")
    parser.add_argument("--port", type=int, default=8791)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = args.run or _identify(Path(tmp) / "run")
        seconds, with_read, size, frames = _write_time(run, Path(tmp) / "report.html")
        view = min(_view_time([str(run)], args.port + i) for i in range(3))
        model_view = _view_time([str(MODEL), "--data", str(RECORDING)], args.port + 3)
    ref = args.reference_s
    unit = (lambda s: f" ({s / ref:.3f} R)") if ref else (lambda s: "")
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"report.html of an identified real hand run ({frames} frames, {run.name}): "
          f"{size / 1e6:.2f} MB (target ≤ 5 MB)")  # fmt: skip
    print(f"built and written in {seconds:.3f} s{unit(seconds)} (target ≤ 1 s), best of 5; "
          f"with the run directory read first (kinid report): {with_read:.3f} s"
          f"{unit(with_read)}")  # fmt: skip
    print(f"kinid view RUN: page served {view:.2f} s{unit(view)} after the start (target ≤ 3 s)")
    print(f"kinid view MODEL --data RECORDING (no run, initial guess first): {model_view:.2f} s"
          f"{unit(model_view)}, once")  # fmt: skip
    print(f"load average (1, 5, 15 min): {load}")
    if ref:
        print(f"reference_s={ref:.3f}")


if __name__ == "__main__":
    main()
