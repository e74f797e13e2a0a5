"""Accuracy benchmark: does ``kinid identify`` (default settings) recover the true joints?

For each case and noise level a recording with a known truth is simulated the way
``kinid simulate`` makes one (smooth motion, moving root, unknown tracker offsets of up to 25° and
3 cm, 2 % dropouts in gaps), with a start model whose axes are tilted by 10° and points moved by
5 mm. Then, for every gauge-free joint entry (``kinid evaluate``), the axis error (deg) and line
error (mm) of:

- ``identify``: ``kinid identify --robot start.urdf --data data.npz`` run as a subprocess with
  the CLI's default settings (so what is measured is what a user gets), with its wall time,
  ``val_mse`` and the reported standard errors (``joints.<name>.std``, when refinement ran);
- ``floor``: the noise floor, the same estimator (:func:`kinid.identify.refinement.refine.refine`)
started
  at the truth: the true model with the true tracker offsets, the true per-frame angles;
- ``sara`` (1-DOF knee only): the classical functional reference, SARA's axis with the SCoRE
  least-squares point on it (:func:`kinid.identify.start.functional.sara_axis`) from the raw femur
  and
  tibia poses of the training frames. Those are the tracker (measured) frames, the frames in which
  ``truth.json`` and ``report.json`` express the joints, so the estimates compare directly;
- ``functional`` (1-DOF knee only): kinid's own cheap start
  (:func:`kinid.identify.start.functional.hinge_axis` and
  :func:`kinid.identify.start.functional.pivot_point`).

Cases: ``knee_1dof`` (femur, tibia tracked), ``knee_3dof`` (femur, tibia; two untracked
intermediate bodies), ``finger_4dof`` (every segment tracked), ``arm_6dof`` (only base and flange).
Noise levels: ``0.1`` (0.1 mm / 0.1°), ``0.5`` (0.5 mm / 0.2°), ``1.0`` (1.0 mm / 0.3°).

Writes ``--out`` (JSON, every run and entry) and prints markdown tables: first the distribution
over the recordings (``--seeds N``: N independently simulated recordings per case, each with
its own motion, tracker offsets, dropouts and start errors) of each gauge-free entry's error
relative to that recording's floor, then the RMS over recordings and every run. ``--first-seed``
and ``--start-error`` make recordings and starts that development never saw (for example
``--first-seed 100 --start-error 8,5``). Runs one thing at a
time; set ``OMP_NUM_THREADS`` to control the threads (the subprocess inherits the environment).

    python benchmarks/bench_accuracy.py [--cases knee_1dof,finger_4dof] [--noise 0.5]
        [--frames 5000] [--seeds 10] [--first-seed 100] [--start-error 8,5]
        [--out results.json] [--quick] [--tables results.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "models"


@dataclass(frozen=True)
class Case:
    """A benchmark case: the true model and the bodies the recording tracks."""

    model: str
    track: tuple[str, ...]
    reference: bool = False


CASES = {
    "knee_1dof": Case("knee_1dof.urdf", ("femur", "tibia"), reference=True),
    "knee_3dof": Case("knee_3dof.xml", ("femur", "tibia")),
    "finger_4dof": Case("finger_4dof.urdf", ("metacarpal", "proximal", "middle", "distal")),
    "arm_6dof": Case("arm_6dof.urdf", ("base_link", "flange")),
}
NOISE = {"0.1": (0.1, 0.1), "0.5": (0.5, 0.2), "1.0": (1.0, 0.3)}
"""Noise level name → (position noise mm, rotation noise deg) per axis."""
DROPOUT = 0.02
PERTURB_DEG = 10.0
PERTURB_MM = 5.0


def _simulate(
    case: Case,
    noise: tuple[float, float],
    frames: int,
    seed: int,
    work: Path,
    start_error: tuple[float, float] = (PERTURB_DEG, PERTURB_MM),
):
    """Simulate like ``kinid simulate --tracker-offsets --dropout 0.02 --perturb-*``.

    Returns:
        ``(data path, start model path, recording, truth, q)``.
    """
    import kinid
    from kinid.errors import ExportError
    from kinid.recording.io import write_recording
    from kinid.tools.simulate import perturb, simulate

    model = kinid.load_robot(MODELS / case.model)
    recording, truth, q = simulate(
        model,
        frames,
        noise_mm=noise[0],
        noise_deg=noise[1],
        seed=seed,
        track=list(case.track),
        dropout=DROPOUT,
        tracker_offsets=True,
    )
    start = perturb(model, *start_error, seed=seed)
    work.mkdir(parents=True, exist_ok=True)
    data = work / "data.npz"
    write_recording(recording, data)
    (work / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    start_path = work / "start.urdf"
    try:
        start.to_urdf(start_path)
    except ExportError:  # a model URDF cannot express: start from MJCF
        start_path = work / "start.xml"
        start.to_mjcf(start_path)
    return data, start_path, recording, truth, q


def _entries(errors: dict, joints: dict | None = None) -> dict:
    """``kinid evaluate`` errors per joint and side, with the reported std where present."""
    out: dict = {}
    for name, sides in errors.items():
        for side, entry in sides.items():
            if entry is None:
                continue
            std = ((joints or {}).get(name) or {}).get("std") or {}
            out.setdefault(name, {})[side] = {
                "frame": entry["frame"],
                "axis_deg": entry["axis_deg"],
                "line_mm": entry["line_mm"],
                "axis_std_deg": std.get(f"axis_in_{side}_deg"),
                "line_std_mm": std.get(f"point_in_{side}_mm"),
            }
    return out


def _run_identify(data: Path, start: Path, work: Path, extra: list[str]) -> dict:
    """``kinid identify`` at its defaults as a subprocess: errors, std, val_mse, wall time."""
    from kinid.tools.evaluate import compare_joints

    out = work / "run"
    cmd = [sys.executable, "-m", "kinid", "identify", "--robot", str(start), "--data", str(data)]
    cmd += ["--out", str(out), "-q", *extra]
    began = time.perf_counter()
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=os.environ.copy())
    wall = time.perf_counter() - began
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
        return {"method": "identify", "wall_s": wall, "error": "\n".join(tail)}
    report = json.loads((out / "report.json").read_text())
    truth = json.loads((work / "truth.json").read_text())
    refinement = report.get("refinement") or {}
    return {
        "method": "identify",
        "wall_s": wall,
        "val_mse": report.get("metrics", {}).get("val_mse"),
        "refinement": {k: refinement.get(k) for k in ("iterations", "converged")}
        if refinement
        else None,
        "timing": report.get("timing"),
        "exploration": _exploration(report.get("exploration")),
        "identifiability": {
            name: entry["identifiability"]
            for name, entry in report.get("joints", {}).items()
            if "identifiability" in entry
        },
        "joints": _entries(compare_joints(report, truth), report.get("joints")),
    }


def _exploration(found: dict | None) -> dict | None:
    """The explore stage's summary: starts, distinct optima, what it kept, its seconds."""
    if not found:
        return None
    keys = ("starts", "refined", "distinct_optima", "kept", "seconds", "ambiguous_joints")
    return {key: found.get(key) for key in keys}


def _noise_floor(case: Case, recording, truth: dict, q: np.ndarray) -> dict:
    """Refinement started at the truth: true model, true tracker offsets, true angles."""
    import kinid
    from kinid.tools.evaluate import compare_joints
    from kinid.tools.noise_floor import noise_floor

    began = time.perf_counter()
    floor = noise_floor(kinid.load_robot(MODELS / case.model), recording, truth, q)
    return {
        "method": "floor",
        "wall_s": time.perf_counter() - began,
        "refinement": {
            "iterations": floor.outcome.iterations,
            "converged": floor.outcome.converged,
        },
        "joints": _entries(compare_joints({"joints": floor.joints}, truth), floor.joints),
    }


def _training_frames(recording, val_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """Femur and tibia poses of the frames identify trains on (the first 90 % measured)."""
    names = recording.bodies
    parent, child = recording.poses[names[0]], recording.poses[names[1]]
    both = np.flatnonzero(
        np.isfinite(parent).all(axis=(1, 2)) & np.isfinite(child).all(axis=(1, 2))
    )
    keep = both[: len(both) - max(int(round(val_fraction * len(both))), 1)]
    return parent[keep], child[keep]


def _references(case: Case, recording, truth: dict) -> list[dict]:
    """SARA (+ SCoRE point) and kinid's functional start on the two tracked segments."""
    from kinid.identify.run import IdentifyConfig
    from kinid.identify.start.functional import hinge_axis, pivot_point, relative_poses, sara_axis
    from kinid.tools.evaluate import compare_joints

    (joint,) = truth["joints"]
    parent_name, child_name = recording.bodies[:2]
    parent, child = _training_frames(recording, IdentifyConfig().val_fraction)
    rows = []
    began = time.perf_counter()
    sara = sara_axis(parent, child)
    found = {
        "parent_frame": parent_name,
        "axis_in_parent": sara.axis_in_parent.tolist(),
        "point_in_parent": sara.point_in_parent.tolist(),
        "child_frame": child_name,
        "axis_in_child": sara.axis_in_child.tolist(),
        "point_in_child": sara.point_in_child.tolist(),
    }
    rows.append(
        {
            "method": "sara",
            "wall_s": time.perf_counter() - began,
            "joints": _entries(compare_joints({joint: found}, truth)),
        }
    )
    began = time.perf_counter()
    relative = relative_poses(parent, child)
    axis_a, axis_b, _ = hinge_axis(relative)
    point_a, point_b, _ = pivot_point(relative)
    found = {
        "parent_frame": parent_name,
        "axis_in_parent": axis_a.tolist(),
        "point_in_parent": point_a.tolist(),
        "child_frame": child_name,
        "axis_in_child": axis_b.tolist(),
        "point_in_child": point_b.tolist(),
    }
    rows.append(
        {
            "method": "functional",
            "wall_s": time.perf_counter() - began,
            "joints": _entries(compare_joints({joint: found}, truth)),
        }
    )
    return rows


def run_case(
    name: str,
    level: str,
    frames: int,
    seed: int,
    extra: list[str],
    start_error: tuple[float, float] = (PERTURB_DEG, PERTURB_MM),
) -> list[dict]:
    """Every method on one simulated recording; one result dict per method.

    ``start_error`` is the start model's axis tilt (degrees) and point shift (millimetres).
    """
    case = CASES[name]
    with tempfile.TemporaryDirectory(prefix=f"kinid-bench-{name}-") as tmp:
        work = Path(tmp)
        data, start, recording, truth, q = _simulate(
            case, NOISE[level], frames, seed, work, start_error
        )
        rows = [_run_identify(data, start, work, extra)]
        try:
            rows.append(_noise_floor(case, recording, truth, q))
        except Exception as exc:  # report, keep benchmarking the other cases
            rows.append({"method": "floor", "error": f"{type(exc).__name__}: {exc}"})
        if case.reference:
            rows.extend(_references(case, recording, truth))
    common = {"case": name, "noise": level, "noise_mm": NOISE[level][0]}
    common |= {"noise_deg": NOISE[level][1], "frames": frames, "seed": seed}
    common["start_model"] = start.name
    common["start_error"] = {"axis_deg": start_error[0], "point_mm": start_error[1]}
    return [common | row for row in rows]


def _rms(values: list[float]) -> float | None:
    values = [v for v in values if v is not None]
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else None


def _fmt(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}g}"


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def _reference(methods: dict, method: str) -> str:
    entries = methods.get(method, [])
    if not entries:
        return ""
    axis = _rms([e["axis_deg"] for e in entries])
    return f"{_fmt(axis)} / {_fmt(_rms([e['line_mm'] for e in entries]))}"


def tables(rows: list[dict]) -> str:
    """Markdown: per gauge-free entry (RMS over seeds) and per run (time, val_mse)."""
    groups: dict = {}
    for row in rows:
        if "error" in row:
            continue
        key = (row["case"], row["noise"])
        for joint, sides in row["joints"].items():
            for side, entry in sides.items():
                slot = groups.setdefault(key, {}).setdefault((joint, side), {})
                slot.setdefault(row["method"], []).append(entry)
    lines = [
        "| case | noise | joint (side) | axis ° identify | floor | ×floor | max err/std "
        "| line mm identify | floor | ×floor | max err/std | SARA ° / mm | functional ° / mm |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (case, level), entries in groups.items():
        noise = "{} mm / {}°".format(*NOISE[level])
        for (joint, side), methods in entries.items():
            found, floor = methods.get("identify", []), methods.get("floor", [])
            axis = _rms([e["axis_deg"] for e in found])
            axis_floor = _rms([e["axis_deg"] for e in floor])
            line = _rms([e["line_mm"] for e in found])
            line_floor = _rms([e["line_mm"] for e in floor])
            axis_z = [_ratio(e["axis_deg"], e["axis_std_deg"]) for e in found]
            line_z = [_ratio(e["line_mm"], e["line_std_mm"]) for e in found]
            axis_z = [z for z in axis_z if z is not None]
            line_z = [z for z in line_z if z is not None]
            axis_z_max = max(axis_z) if axis_z else None
            line_z_max = max(line_z) if line_z else None
            lines.append(
                f"| {case} | {noise} | {joint} ({side}) | {_fmt(axis)} | {_fmt(axis_floor)} "
                f"| {_fmt(_ratio(axis, axis_floor), 2)} | {_fmt(axis_z_max, 2)} "
                f"| {_fmt(line)} | {_fmt(line_floor)} | {_fmt(_ratio(line, line_floor), 2)} "
                f"| {_fmt(line_z_max, 2)} | {_reference(methods, 'sara')} "
                f"| {_reference(methods, 'functional')} |"
            )
    lines += [
        "",
        "| case | noise | seed | method | wall s | val_mse | refinement | note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        refinement = row.get("refinement") or {}
        refined = (
            f"{refinement.get('iterations')} it, converged {refinement.get('converged')}"
            if refinement
            else ""
        )
        note = row.get("error", "").replace("\n", " ")[:120]
        poorly = [f"{j}: {v}" for j, v in (row.get("identifiability") or {}).items()]
        poorly = [p for p in poorly if "well determined" not in p]
        note = note or "; ".join(poorly)
        lines.append(
            f"| {row['case']} | {row['noise']} | {row['seed']} | {row['method']} "
            f"| {_fmt(row.get('wall_s'))} | {_fmt(row.get('val_mse'))} | {refined} | {note} |"
        )
    return "\n".join(lines)


def distributions(rows: list[dict]) -> str:
    """Markdown: per case and gauge-free entry, the distribution over recordings (seeds).

    Per recording the identify error is divided by that recording's floor (the estimator
    started at the truth); the table gives the share of recordings within 1.5× the floor, the
    median and worst ratio, the RMS error over the recordings against the floor's RMS (the
    Monte Carlo noise floor), and the share whose error is over 3 reported standard errors.
    """
    paired: dict = {}
    for row in rows:
        if "error" in row:
            continue
        for joint, sides in row["joints"].items():
            for side, entry in sides.items():
                key = (row["case"], row["noise"], joint, side)
                paired.setdefault(key, {}).setdefault(row["seed"], {})[row["method"]] = entry
    lines = [
        "| case | noise | joint (side) | recordings | axis ≤1.5× floor | axis ×floor median "
        "(worst) | line ≤1.5× floor | line ×floor median (worst) | RMS ×RMS floor (axis / line) "
        "| > 3 std |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (case, level, joint, side), seeds in paired.items():
        both = [m for m in seeds.values() if "identify" in m and "floor" in m]
        if not both:
            continue
        ratios = {}
        for kind in ("axis_deg", "line_mm"):
            ratios[kind] = sorted(m["identify"][kind] / max(m["floor"][kind], 1e-12) for m in both)
        over = 0
        for m in both:
            found = m["identify"]
            z = [
                _ratio(found["axis_deg"], found["axis_std_deg"]),
                _ratio(found["line_mm"], found["line_std_mm"]),
            ]
            over += any(v is not None and v > 3.0 for v in z)
        noise = "{} mm / {}°".format(*NOISE[level])

        def share(values: list[float]) -> str:
            return f"{100.0 * sum(v <= 1.5 for v in values) / len(values):.0f} %"

        def spread(values: list[float]) -> str:
            return f"{_fmt(float(np.median(values)), 2)} ({_fmt(values[-1], 2)})"

        monte_carlo = [
            _ratio(_rms([m["identify"][k] for m in both]), _rms([m["floor"][k] for m in both]))
            for k in ("axis_deg", "line_mm")
        ]
        lines.append(
            f"| {case} | {noise} | {joint} ({side}) | {len(both)} "
            f"| {share(ratios['axis_deg'])} | {spread(ratios['axis_deg'])} "
            f"| {share(ratios['line_mm'])} | {spread(ratios['line_mm'])} "
            f"| {_fmt(monte_carlo[0], 2)} / {_fmt(monte_carlo[1], 2)} "
            f"| {100.0 * over / len(both):.0f} % |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    parser.add_argument("--noise", default=",".join(NOISE), help="comma-separated noise levels")
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--seeds", type=int, default=1, help="N seeds per case and noise")
    parser.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="the seeds are FIRST..FIRST+N-1 (default 0): recordings not used in development",
    )
    parser.add_argument(
        "--start-error",
        default=f"{PERTURB_DEG:g},{PERTURB_MM:g}",
        metavar="DEG,MM",
        help="the start model's axis tilt and point shift (default %(default)s)",
    )
    parser.add_argument("--quick", action="store_true", help="1000 frames, noise 0.5 only")
    parser.add_argument("--out", type=Path, default=Path("bench_accuracy_results.json"))
    parser.add_argument(
        "--identify-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra argument for kinid identify (repeatable; default: none, the CLI defaults)",
    )
    parser.add_argument(
        "--tables", type=Path, default=None, help="print the tables of an earlier --out and stop"
    )
    args = parser.parse_args(argv)
    if args.tables is not None:
        rows = json.loads(args.tables.read_text())["rows"]
        print(distributions(rows) + "\n\n" + tables(rows))
        return 0
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    levels = [n.strip() for n in args.noise.split(",") if n.strip()]
    frames = args.frames
    if args.quick:
        frames, levels = 1000, ["0.5"]
    for value, known, what in ((cases, CASES, "case"), (levels, NOISE, "noise level")):
        unknown = [v for v in value if v not in known]
        if unknown:
            parser.error(f"unknown {what} {', '.join(unknown)}; available: {', '.join(known)}")
    try:
        tilt, shift = (float(v) for v in args.start_error.split(","))
    except ValueError:
        parser.error(f"--start-error takes DEG,MM (two numbers), not {args.start_error!r}")
    rows: list[dict] = []
    for name in cases:
        for level in levels:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                print(f"{name} noise {level} seed {seed} ...", file=sys.stderr, flush=True)
                rows.extend(run_case(name, level, frames, seed, args.identify_arg, (tilt, shift)))
                args.out.write_text(json.dumps({"rows": rows}, indent=2) + "\n")
    print(distributions(rows))
    print()
    print(tables(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
