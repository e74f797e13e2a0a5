"""Skin markers as points vs rigid clusters: joint accuracy and frames kept (issue 25 item 4).

The 1-DOF knee and the 4-joint finger, 4 markers per segment (random places on it), 0.5 mm
marker noise per axis, 20 % of each marker's samples missing in bursts of 5-50 frames, the whole
model moving in the world. The markers are written to a C3D file (``SEGMENT:MARKER`` labels) and
read twice: as points (format ``c3d-markers``, every marker a learned point on its segment) and
as rigid clusters (format ``c3d``, a segment pose where 3 of its markers are visible). Both start
from the model perturbed by 10° / 5 mm.

Each joint's line is compared with the truth in its parent segment (in its child segment where
another moving joint comes between: the MCP flexion below the abduction), the estimated segment
registered onto the true one by its markers (the learned marker points, or the cluster's marker
coordinates through the learned tracker offset): the axis angle, and the distance between the
lines at the point of the true line closest to the segment's markers. The floor is the marker
chain refined from the truth (true geometry, marker points and angles; ``kinid.tools.noise_floor``
does the same for poses), as the marker path refines it: the root segment's pose in each frame
corrected with the angles, its markers residuals too
(:mod:`kinid.identify.refinement.root_pose`). The marker path minimises the same cost on the
same frames, so where it converges it lands on that optimum. The row "floor, root exact" refines
from the truth with the root's true poses taken as exact (its markers unused): what a root known
without error would give; the gap between the two floors is what measuring the root by its
markers costs.

Usage::

    python benchmarks/bench_markers.py [--frames 3000] [--seeds 0,1] [--cases knee_1dof,finger_4dof]
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

import kinid
from kinid.tools.simulate import perturb, simulate

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
CASES = {
    "knee_1dof": ("knee_1dof.urdf", ("femur", "tibia"), 40.0),
    "finger_4dof": ("finger_4dof.urdf", ("metacarpal", "proximal", "middle", "distal"), 12.0),
}
"""Case → (model, segments, half-size of the box the markers sit in around a segment, mm)."""
MARKERS = 4
NOISE_MM = 0.5
MISSING = 0.2
METHODS = ("markers", "clusters", "floor", "floor, root exact")
"""The table's rows per case."""


def _bursts(rng: np.random.Generator, frames: int, share: float) -> np.ndarray:
    """``(frames,)`` bool, True in gaps of 5-50 frames covering ``share`` of the frames."""
    gone = np.zeros(frames, dtype=bool)
    while gone.mean() < share:
        start, length = int(rng.integers(frames)), int(rng.integers(5, 51))
        gone[start : start + length] = True
    return gone


def simulate_markers(
    model: kinid.KinematicModel,
    segments: list[str],
    frames: int,
    *,
    seed: int = 0,
    box_mm: float = 40.0,
    markers: int = MARKERS,
    noise_mm: float = NOISE_MM,
    missing: float = MISSING,
) -> tuple[kinid.Recording, dict]:
    """Markers ``SEGMENT:Mk`` on each segment, moving with :func:`kinid.tools.simulate`.

    Returns:
        The recording (points, metres) and the truth: ``markers`` (segment → ``(n, 3)`` marker
        coordinates in the segment frame), ``q`` (true coordinates), ``world`` (segment →
        ``(m, 4, 4)`` true world poses).
    """
    clean, _, q = simulate(model, frames, noise_mm=0.0, noise_deg=0.0, seed=seed, track=segments)
    rng = np.random.default_rng([seed, 7])
    points, layout = {}, {}
    for segment in segments:
        layout[segment] = rng.uniform(-box_mm, box_mm, size=(markers, 3)) * 1e-3
        world = clean.poses[segment]
        for k, local in enumerate(layout[segment]):
            track = world[:, :3, :3] @ local + world[:, :3, 3]
            track = track + rng.normal(0.0, noise_mm * 1e-3, size=track.shape)
            track[_bursts(rng, frames, missing)] = np.nan
            points[f"{segment}:M{k + 1}"] = track
    recording = kinid.Recording.from_arrays({}, clean.time, points=points)
    return recording, {"markers": layout, "q": q, "world": clean.poses}


def write_c3d(recording: kinid.Recording, path: Path) -> None:
    """The recording's points as a C3D file in millimetres (needs ezc3d)."""
    import ezc3d

    c3d = ezc3d.c3d()
    names = list(recording.points)
    data = np.stack([recording.points[n] for n in names], axis=1) * 1e3  # (m, n, 3)
    block = np.ones((4, len(names), recording.n_frames))
    block[:3] = np.moveaxis(data, (0, 1, 2), (2, 1, 0))
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(recording.rate() or 100.0)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = names
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["data"]["points"] = np.nan_to_num(block)  # gaps as 0, 0, 0
    c3d.write(str(path))


def _kabsch(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    from kinid.recording.formats.c3d_clusters import fit_cluster_poses

    return fit_cluster_poses(source, target[None])[0][0]


def _segment_markers(run, segment: str, layout_of: dict) -> np.ndarray:
    """``(n, 3)`` the run's marker coordinates on ``segment`` (its model frame)."""
    model, index = run.model, {n: i for i, n in enumerate(run.model.frame_names)}
    if (
        segment in run.chain.bodies
    ):  # a pose-tracked segment: its cluster layout through the tracker
        tracker = run.chain.trackers[run.chain.bodies.index(segment)]
        offset = model.frame_transforms[index[tracker]].matrix()
        return layout_of[segment] @ offset[:3, :3].T + offset[:3, 3]
    frames = [b for b in run.chain.bodies if model.parent(b) == segment]
    return np.stack([model.frame_transforms[index[f]].matrix()[:3, 3] for f in frames])


def _segment_of(model, joint: str, segments) -> str:
    """The marker segment a joint's line is compared in (see :func:`line_errors`)."""
    body = next(f for f in model.frame_names if joint in model.frame_joint_names(f))
    parent, crossed = model.parent(body), False
    while parent not in segments:
        crossed |= any(model.joint(j).ndof for j in model.frame_joint_names(parent))
        parent = model.parent(parent)
    return body if crossed and body in segments else parent


def line_errors(run, truth_model, truth: dict, layout_of: dict) -> dict[str, tuple[float, float]]:
    """Joint → (axis error deg, line distance mm) in its parent segment (module docstring).

    A joint whose parent segment is reached through another moving joint (the finger's MCP
    flexion, below the abduction) is compared in its child segment: its line in the parent
    moves with that joint's angle, whose zero is a gauge, while in the child it is fixed.
    """
    out = {}
    for joint in truth_model.joint_names:
        entries = []
        for model in (run.model, truth_model):
            parent = _segment_of(model, joint, truth["markers"])
            with torch.no_grad():
                q0 = model.qpos0()
                frames = model.joint_frame_poses(q0)
                world = model(q0, frames=[parent])[parent].double().numpy()
            pose = np.linalg.inv(world) @ frames[joint].double().numpy()
            line = model.joint(joint).lines()[0]
            axis = pose[:3, :3] @ np.asarray(line.axis, dtype=float)
            axis /= np.linalg.norm(axis)
            entries.append((parent, axis, pose[:3, :3] @ line.point + pose[:3, 3]))
        (parent, axis, point), (_, true_axis, true_point) = entries
        found = _segment_markers(run, parent, layout_of)
        fit = _kabsch(found, truth["markers"][parent])
        axis, point = fit[:3, :3] @ axis, fit[:3, :3] @ point + fit[:3, 3]
        centre = truth["markers"][parent].mean(0)
        foot = true_point + true_axis * np.dot(centre - true_point, true_axis)
        near = point + axis * np.dot(foot - point, axis)
        angle = np.degrees(np.arccos(min(1.0, abs(float(np.dot(axis, true_axis))))))
        out[joint] = (float(angle), float(1e3 * np.linalg.norm(near - foot)))
    return out


def cluster_layouts(recording: kinid.Recording, segments: list[str]) -> dict[str, np.ndarray]:
    """Segment → its markers in the cluster frame the ``c3d`` reader defines (metres)."""
    out = {}
    for segment in segments:
        track = np.stack([recording.points[f"{segment}:M{k + 1}"] for k in range(MARKERS)], 1)
        first = int(np.flatnonzero(np.isfinite(track).all(axis=(1, 2)))[0])
        out[segment] = track[first] - track[first].mean(0)
    return out


class _Floor:
    """What :func:`line_errors` reads of a run, for the floor."""

    def __init__(self, model, chain, recording):
        self.model, self.chain, self.recording = model, chain, recording


def marker_floor(model, recording: kinid.Recording, truth: dict, exact_root: bool = False):
    """The marker chain refined from the truth (see the module docstring).

    ``exact_root``: the root segment's poses are the true ones (through the fitted layout's
    offset), taken as exact, not its markers' rigid fit refined with the angles: what the other
    markers give when the anchor is known.
    """
    from kinid.geometry import np_matrix_to_quat, np_nearest_rotation
    from kinid.identify.chain import REGISTRATION, TrackedChain
    from kinid.identify.config import IdentifyConfig
    from kinid.identify.learning.dataset import PoseDataset
    from kinid.identify.markers import bind_markers
    from kinid.identify.refinement.refine import RefineSettings
    from kinid.identify.refinement.root_pose import FrameUnknowns, RootMarkers, refine_frames
    from kinid.model.kinematic_model import BODY_TRANSFORMS

    bound = bind_markers(model, recording)
    chain = TrackedChain(model, bound.bodies, points=list(bound.points))
    index = {n: i for i, n in enumerate(model.frame_names)}
    root = bound.meta["marker_anchor"]["segment"]
    fitted, world = bound.poses[root], truth["world"][root]
    good = np.isfinite(fitted[:, 0, 0])
    relative = np.linalg.inv(world[good]) @ fitted[good]
    offset = np.eye(4)
    offset[:3, :3] = np_nearest_rotation(relative[:, :3, :3].mean(0))
    offset[:3, 3] = relative[:, :3, 3].mean(0)
    if exact_root:
        exact = np.full_like(fitted, np.nan)
        exact[good] = world[good] @ offset
        bound = replace(bound, poses={**bound.poses, root: exact})
    with torch.no_grad():
        for body, tracker in zip(chain.bodies, chain.trackers, strict=True):
            transform = model.frame_transforms[index[tracker]]
            if body == root:
                transform.quat_raw.copy_(torch.as_tensor(np_matrix_to_quat(offset[:3, :3])))
                transform.pos.copy_(torch.as_tensor(offset[:3, 3]))
            else:
                k = int(body.rsplit("__M", 1)[1]) - 1
                transform.pos.copy_(torch.as_tensor(truth["markers"][model.parent(body)][k]))
    config = IdentifyConfig()
    dataset = PoseDataset(bound, chain, config.val_fraction)
    groups = [g for g in model.parameter_groups() if g != BODY_TRANSFORMS]
    params = chain.geometry_parameters((*groups, REGISTRATION))
    batch = dataset.batch(dataset.train_frames)
    q_true = torch.as_tensor(truth["q"][dataset.train_frames], dtype=torch.float64)
    settings = RefineSettings(pos_scale=config.train.pos_scale, rot_scale=config.train.rot_scale)
    markers = None if exact_root else RootMarkers.of(bound, root)
    refine_frames(FrameUnknowns(chain, markers), params, batch, q_true, settings)
    layout = {root: np.asarray(bound.meta["marker_anchor"]["layout"])}
    return _Floor(model, chain, bound), layout


def run_case(case: str, frames: int, seed: int, work: Path) -> list[dict]:
    """Rows (markers, clusters, floor, floor with the root exact) of one case and seed."""
    from kinid.identify.config import IdentifyConfig
    from kinid.recording.formats.c3d import read_c3d, read_c3d_markers

    identify = importlib.import_module("kinid.identify.run").identify
    file, segments, box = CASES[case]
    model = kinid.load_robot(MODELS / file)
    recording, truth = simulate_markers(model, list(segments), frames, seed=seed, box_mm=box)
    work.mkdir(parents=True, exist_ok=True)
    path = work / f"{case}_{seed}.c3d"
    write_c3d(recording, path)
    rows = []
    for method, read in (("markers", read_c3d_markers), ("clusters", read_c3d)):
        data = read(path)
        start = perturb(kinid.load_robot(MODELS / file), 10.0, 5.0, seed=seed)
        began = time.perf_counter()
        run = identify(start, data, IdentifyConfig(seed=seed))
        seconds = time.perf_counter() - began
        layouts = cluster_layouts(recording, list(segments))
        if method == "markers":
            anchor = run.recording.meta["marker_anchor"]
            layouts = {anchor["segment"]: np.asarray(anchor["layout"])}
        errors = line_errors(run, model, truth, layouts)
        rows.append(_row(case, seed, method, errors, int(run.dataset.usable.sum()), seconds))
    for method, exact in (("floor", False), ("floor, root exact", True)):
        floor, layouts = marker_floor(
            kinid.load_robot(MODELS / file), read_c3d_markers(path), truth, exact_root=exact
        )
        errors = line_errors(floor, model, truth, layouts)
        rows.append(_row(case, seed, method, errors, None, None))
    return rows


def _row(case, seed, method, errors, kept, seconds) -> dict:
    axes = [a for a, _ in errors.values()]
    lines = [d for _, d in errors.values()]
    return {
        "case": case,
        "seed": seed,
        "method": method,
        "axis_deg": float(np.sqrt(np.mean(np.square(axes)))),
        "line_mm": float(np.sqrt(np.mean(np.square(lines)))),
        "frames_kept": kept,
        "seconds": seconds,
        "joints": errors,
    }


def table(rows: list[dict], frames: int) -> str:
    """The markdown table: per case and method, RMS over joints and seeds."""
    out = [
        "| case | method | axis RMS (deg) | line RMS (mm) | × floor (line) | frames kept |",
        "|---|---|---|---|---|---|",
    ]
    for case in dict.fromkeys(r["case"] for r in rows):
        by = {m: [r for r in rows if r["case"] == case and r["method"] == m] for m in METHODS}
        rms = {
            m: (
                float(np.sqrt(np.mean([r["axis_deg"] ** 2 for r in v]))),
                float(np.sqrt(np.mean([r["line_mm"] ** 2 for r in v]))),
            )
            for m, v in by.items()
        }
        for method in METHODS:
            kept = [r["frames_kept"] for r in by[method] if r["frames_kept"] is not None]
            ratio = rms[method][1] / rms["floor"][1]
            shown = f"{np.mean(kept) / frames:.0%}" if kept else "—"
            out.append(
                f"| {case} | {method} | {rms[method][0]:.3f} | {rms[method][1]:.3f} | "
                f"{ratio:.2f} | {shown} |"
            )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Run the cases and print the table (``--json`` writes every row)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000)
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--work", type=Path, default=Path("bench_markers_work"))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    rows = []
    for case in args.cases.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            rows.extend(run_case(case, args.frames, seed, args.work))
            for row in rows[-len(METHODS) :]:
                print(json.dumps({k: v for k, v in row.items() if k != "joints"}), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    print(table(rows, args.frames))
    return 0


if __name__ == "__main__":
    sys.exit(main())
