"""The corpus of third-party model files (tests/corpus.py): counts per package and stage.

    python benchmarks/bench_corpus.py [--out DIR] [--list]

Prints, per package, how many files were checked, how many the reference (MuJoCo / yourdfpy)
refuses, and of the rest how many kinid loads, how many have FK equal to the reference (1e-9),
how many export, compile (or read back) with the same FK, and keep their physics; then the
slowest loads and, with --list, every file that did not pass with the reason.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.corpus import check_file, corpus  # noqa: E402

ORDER = [
    "refused",
    "load-crash",
    "fk-crash",
    "fk-differs",
    "export-refused",
    "export-crash",
    "export-check",
    "export-fk-differs",
    "physics-lost",
    "ok",
]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path)
    parser.add_argument("--list", action="store_true")
    parser.add_argument(
        "--unchanged", action="store_true", help="export at the file's geometry (no edits)"
    )
    args = parser.parse_args()
    work = args.out or Path(tempfile.mkdtemp(prefix="kinid-corpus-"))
    work.mkdir(parents=True, exist_ok=True)
    files = corpus()
    start = time.perf_counter()
    outcomes = [check_file(pkg, path, work, identified=not args.unchanged) for pkg, path in files]
    wall = time.perf_counter() - start
    print(f"{len(files)} files in {wall:.0f} s (exports in {work})\n")
    print(
        "| package | files | reference refuses | loaded | FK exact | export checks | physics kept |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for package in sorted({o.package for o in outcomes}):
        rows = [o for o in outcomes if o.package == package]
        stages = Counter(o.stage for o in rows)
        checked = [o for o in rows if o.stage != "reference-refuses"]
        loaded = [o for o in checked if o.stage not in ("refused", "load-crash")]
        exact = [o for o in loaded if o.stage not in ("fk-crash", "fk-differs")]
        exported = [o for o in exact if o.stage in ("physics-lost", "ok")]
        print(
            f"| {package} | {len(rows)} | {stages['reference-refuses']} | {len(loaded)} "
            f"| {len(exact)} | {len(exported)} | {stages['ok']} |"
        )
    print()
    slow = sorted(
        (o for o in outcomes if o.load_seconds == o.load_seconds), key=lambda o: -o.load_seconds
    )[:5]
    for o in slow:
        print(f"load {o.load_seconds:6.2f} s  {o.frames:4d} frames {o.dof:3d} dof  {o.name}")
    if args.list:
        print()
        for o in sorted(outcomes, key=lambda o: ORDER.index(o.stage) if o.stage in ORDER else -1):
            if o.stage != "ok":
                print(f"{o.stage:18s} {o.name}: {o.detail[:300]}")


if __name__ == "__main__":
    main()
