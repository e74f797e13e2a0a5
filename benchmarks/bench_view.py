"""report.html and kinid view on the real hand (3000 frames): size, write time, start time.

usage: python benchmarks/bench_view.py [--run RUN_DIR] [--reference-s X]

Without ``--run`` the real hand's start model (``hand_init.xml``) stands in for the identified
one, with a tracker per tracked body and angles of zero: the page then has exactly a hand run's
size (every body, line and tracker, 3000 frames); with ``--run`` (a ``kinid identify`` run of the
real hand) it is that run's page. Printed: the page's size, the time to build and write it (best
of 5, in this process, with the models loaded), and the time from starting ``kinid view`` to the
page served (HTTP 200), best of 3. Give ``--reference-s`` (``python
/work/shared/bench/machine_speed.py``, measured in the same session) to also state them in R
units (seconds / reference_s). Targets: ≤ 5 MB, ≤ 1 s to write, ≤ 3 s to serve.
"""

from __future__ import annotations

import argparse
import copy
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "hand_testbench"


def _page_parts(run: Path | None) -> tuple[dict, Path | None]:
    import kinid
    from kinid.recording.io import read_recording
    from kinid.view.report import load_run_dir

    if run is not None:
        return load_run_dir(run), run
    start = kinid.load_robot(DATA / "hand_init.xml")
    recording = read_recording(DATA / "poses.npz")
    identified = copy.deepcopy(start)
    for body in recording.bodies:
        identified.add_tracker(body)
    report = {"data": {"anchor": "ZF_MCP"}, "joints": {}, "model": {"source": "hand_init.xml"}}
    parts = {
        "start": start,
        "identified": identified,
        "angles": np.zeros((recording.n_frames, start.n_dof)),
        "recording": recording,
        "report": report,
        "model_path": DATA / "hand_init.xml",
        "notes": [],
    }
    return parts, None


def _write_time(parts: dict, figures: Path | None, out: Path) -> tuple[float, int]:
    from kinid.atomic import atomic_write_text
    from kinid.view.report import parts_page

    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        page = parts_page(parts, figures)
        atomic_write_text(out, page)
        best = min(best, time.perf_counter() - start)
    return best, out.stat().st_size


def _view_time(run: Path | None, port: int) -> float:
    target = [str(run)] if run is not None else [str(DATA / "hand_init.xml"), "--data",
                                                  str(DATA / "poses.npz")]  # fmt: skip
    start = time.perf_counter()
    process = subprocess.Popen(
        [sys.executable, "-m", "kinid", "view", *target, "--no-open", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=30) as answer:
                    answer.read()
                    return time.perf_counter() - start
            except OSError:
                if process.poll() is not None or time.perf_counter() - start > 60:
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
    parts, figures = _page_parts(args.run)
    with tempfile.TemporaryDirectory() as tmp:
        seconds, size = _write_time(parts, figures, Path(tmp) / "report.html")
    frames = 0 if parts["angles"] is None else len(parts["angles"])
    view = min(_view_time(args.run, args.port + i) for i in range(3))
    ref = args.reference_s
    unit = (lambda s: f" ({s / ref:.3f} R)") if ref else (lambda s: "")
    print(f"report.html of the real hand ({frames} frames): {size / 1e6:.2f} MB (target ≤ 5 MB)")
    print(f"written in {seconds:.3f} s{unit(seconds)} (target ≤ 1 s), best of 5")
    print(f"kinid view: page served {view:.2f} s{unit(view)} after the start (target ≤ 3 s)")
    if ref:
        print(f"reference_s={ref:.3f}")


if __name__ == "__main__":
    main()
