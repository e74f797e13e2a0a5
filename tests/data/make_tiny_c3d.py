"""Make ``tiny.c3d`` and ``tiny_clusters.json``: two rigid marker clusters on known motions.

Run ``python tests/data/make_tiny_c3d.py`` (needs numpy and ezc3d) to rewrite both files next to
this script; ``tests/test_c3d.py`` imports it for the known motion and to write variants.

- 240 frames at 100 Hz, millimetres, 9 markers: ``FEM1..FEM4`` on segment ``femur`` (a
  non-planar cluster), ``TIB1..TIB4`` on ``tibia`` (a planar marker plate, which makes the
  cross-covariance rank 2, so the reflection fix matters) and one loose marker ``LOOSE``.
- Gaps, written the C3D way (residual -1, coordinates 0), see :data:`GAPS`: FEM2 is missing in
  frames 50-79 (3 visible: still a pose), FEM1 and FEM3 in 120-139 (2 visible: no pose), TIB1 in
  0-9 (so the tibia's first complete frame is 10), TIB4 in 150-169, TIB2-TIB4 in 200-209.
- ``tiny_clusters.json`` defines both segments and gives the femur's reference coordinates
  (:data:`REFERENCE_MM`), not the tibia's (its frame then comes from frame 10).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

RATE = 100.0
FRAMES = 240
HERE = Path(__file__).resolve().parent

SEGMENTS = {
    "femur": ["FEM1", "FEM2", "FEM3", "FEM4"],
    "tibia": ["TIB1", "TIB2", "TIB3", "TIB4"],
}
REFERENCE_MM = {
    "femur": np.array(
        [[70.0, 10.0, 5.0], [-20.0, 90.0, 0.0], [-60.0, -40.0, 30.0], [15.0, -50.0, -80.0]]
    ),
    "tibia": np.array(  # coplanar (z = 12), not centred
        [[60.0, 0.0, 12.0], [0.0, 75.0, 12.0], [-65.0, 10.0, 12.0], [5.0, -70.0, 12.0]]
    ),
}
"""Marker coordinates in each segment frame (mm)."""

LOOSE = "LOOSE"
GAPS = {
    "FEM2": [(50, 80)],
    "FEM1": [(120, 140)],
    "FEM3": [(120, 140)],
    "TIB1": [(0, 10)],
    "TIB4": [(150, 170), (200, 210)],
    "TIB2": [(200, 210)],
    "TIB3": [(200, 210)],
}
"""Marker → ``[start, stop)`` frame ranges where it is missing."""

NO_POSE = {"femur": (120, 140), "tibia": (200, 210)}
"""Segment → the frames where too few markers are visible for a pose."""


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``(m, 3, 3)`` rotations about unit axes ``(m, 3)`` by ``(m,)`` angles (Rodrigues)."""
    k = np.zeros((len(angle), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - np.swapaxes(k, 1, 2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def true_poses() -> dict[str, np.ndarray]:
    """Segment → ``(FRAMES, 4, 4)`` world poses in millimetres (segment → world)."""
    t = np.arange(FRAMES) / RATE
    poses = {}
    for j, name in enumerate(SEGMENTS):
        phase = 0.7 * j
        axis = np.stack(
            [np.cos(1.3 * t + phase), np.sin(0.9 * t), 0.5 + 0.3 * np.cos(2.1 * t)], axis=1
        )
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        angle = 0.3 + 1.2 * np.sin(1.7 * t + phase)  # passes through 0 and up to 1.5 rad
        pose = np.zeros((FRAMES, 4, 4))
        pose[:, :3, :3] = _rotation(axis, angle)
        pose[:, :3, 3] = np.stack(
            [
                150.0 * np.sin(1.1 * t + phase) + 100.0 * j,
                -200.0 + 120.0 * np.cos(0.8 * t),
                300.0 + 80.0 * np.sin(2.3 * t + phase),
            ],
            axis=1,
        )
        pose[:, 3, 3] = 1.0
        poses[name] = pose
    return poses


def marker_tracks() -> tuple[list[str], np.ndarray]:
    """Marker labels and ``(FRAMES, markers, 3)`` positions in mm, NaN in the gaps."""
    labels: list[str] = []
    tracks = []
    for name, pose in true_poses().items():
        labels += SEGMENTS[name]
        reference = REFERENCE_MM[name]
        tracks.append(np.einsum("fij,nj->fni", pose[:, :3, :3], reference) + pose[:, None, :3, 3])
    t = np.arange(FRAMES) / RATE
    loose = np.stack([400.0 + 10 * np.sin(t), 50.0 * t, np.full_like(t, 20.0)], axis=1)
    labels.append(LOOSE)
    points = np.concatenate([*tracks, loose[:, None]], axis=1)
    for marker, ranges in GAPS.items():
        for start, stop in ranges:
            points[start:stop, labels.index(marker)] = np.nan
    return labels, points


def write_c3d(
    path: Path, labels: list[str], points: np.ndarray, *, rate: float = RATE, units: str = "mm"
) -> None:
    """Write ``(frames, markers, 3)`` positions as a float C3D file; NaN is a gap.

    Gaps are written as C3D readers expect: residual -1 and coordinates 0. ``units=""`` leaves
    ``POINT:UNITS`` out.
    """
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    if units:
        c3d.add_parameter("POINT", "UNITS", units)
    missing = np.isnan(points).any(axis=2)  # (frames, markers)
    data = np.ones((4, len(labels), len(points)))
    data[:3] = np.where(missing[..., None], 0.0, points).transpose(2, 1, 0)
    c3d["data"]["points"] = data
    residuals = np.where(missing, -1.0, 0.0).T[None]  # (1, markers, frames)
    c3d["data"]["meta_points"]["residuals"] = residuals
    c3d.write(str(path))


def cluster_definition(with_reference: tuple[str, ...] = ("femur",)) -> dict:
    """The cluster definition, with reference coordinates for the named segments."""
    definition: dict = {"segments": {name: list(m) for name, m in SEGMENTS.items()}}
    definition["reference"] = {
        name: {m: REFERENCE_MM[name][k].tolist() for k, m in enumerate(SEGMENTS[name])}
        for name in with_reference
    }
    return definition


def main() -> None:
    """Write ``tiny.c3d`` and ``tiny_clusters.json`` next to this script."""
    labels, points = marker_tracks()
    write_c3d(HERE / "tiny.c3d", labels, points)
    definition = cluster_definition()
    lines = ["{", '  "segments": {']
    segments = definition["segments"]
    lines += [
        f"    {json.dumps(name)}: {json.dumps(markers)}" + ("," if k < len(segments) - 1 else "")
        for k, (name, markers) in enumerate(segments.items())
    ]
    lines += ["  },", '  "reference": {']
    references = definition["reference"]
    lines += [
        f"    {json.dumps(name)}: {json.dumps(coordinates)}"
        + ("," if k < len(references) - 1 else "")
        for k, (name, coordinates) in enumerate(references.items())
    ]
    lines += ["  }", "}", ""]
    text = "\n".join(lines)
    assert json.loads(text) == definition
    (HERE / "tiny_clusters.json").write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main()
