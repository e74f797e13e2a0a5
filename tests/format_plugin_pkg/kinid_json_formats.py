"""Test plugin for kinid: two file formats in JSON, registered through the ``kinid`` entry point.

- Recording format ``poses-json`` (``.poses.json``, read and write)::

      {"units": "mm", "time": [0.0, 0.01],
       "bodies": {"hand": [[x, y, z, qw, qx, qy, qz], null]}}

  one list per body, one ``[x, y, z, qw, qx, qy, qz]`` row (or ``null``: not tracked) per frame;
  ``units`` (default ``m``) and ``time`` are optional.
- Model format ``chain-json`` (``.chain.json``, read and write)::

      {"name": "arm", "frames": [{"name": "base", "parent": null},
        {"name": "link", "parent": "base", "pos": [0, 0, 0.1],
         "joints": [{"name": "j1", "type": "revolute", "axis": [0, 0, 1]}]}]}
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import kinid
from kinid.atomic import atomic_write_text
from kinid.geometry import np_matrix_to_quat, np_quat_to_matrix


def _load_json(path: Path, error: type[kinid.KinidError]) -> object:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"not a JSON file ({exc})", path=path) from None


class PosesJson(kinid.RecordingFormat):
    """Poses per body and frame as JSON rows ``[x, y, z, qw, qx, qy, qz]``."""

    name = "poses-json"
    suffixes = (".poses.json",)
    description = 'JSON {"bodies": {name: [[x, y, z, qw, qx, qy, qz] or null, ...]}}'

    def read(self, path: Path, *, allow_pickle: bool, units: str | None) -> kinid.Recording:
        data = _load_json(path, kinid.DataError)
        bodies = data.get("bodies") if isinstance(data, dict) else None
        if not isinstance(bodies, dict) or not bodies:
            raise kinid.DataError(
                'expected {"bodies": {"<body>": [[x, y, z, qw, qx, qy, qz], ...]}}', path=path
            )
        poses = {}
        for body, rows in bodies.items():
            pose = np.full((len(rows), 4, 4), np.nan)
            for frame, row in enumerate(rows):
                if row is None:
                    continue
                if not isinstance(row, list) or len(row) != 7:
                    raise kinid.DataError(
                        f"frame {frame}: expected [x, y, z, qw, qx, qy, qz]", path=path, body=body
                    )
                pose[frame] = np.eye(4)
                pose[frame, :3, :3] = np_quat_to_matrix(np.asarray(row[3:], dtype=np.float64))
                pose[frame, :3, 3] = row[:3]
            poses[body] = pose
        return kinid.Recording.from_arrays(
            poses, data.get("time"), source=path, units=units or data.get("units", "m")
        )

    def write(self, recording: kinid.Recording, path: Path) -> None:
        tracked = recording.tracked()
        bodies = {
            body: [
                [*pose[k, :3, 3].tolist(), *np_matrix_to_quat(pose[k, :3, :3]).tolist()]
                if tracked[body][k]
                else None
                for k in range(recording.n_frames)
            ]
            for body, pose in recording.poses.items()
        }
        data: dict = {"units": "m", "bodies": bodies}
        if recording.time is not None:
            data["time"] = recording.time.tolist()
        atomic_write_text(path, json.dumps(data))


class ChainJson(kinid.ModelFormat):
    """A kinematic tree as JSON: frames (parents first) with their fixed transform and joints."""

    name = "chain-json"
    suffixes = (".chain.json",)
    description = 'JSON {"name": ..., "frames": [{"name", "parent", "pos", "quat", "joints"}]}'

    def read(self, path: Path) -> kinid.ModelSpec:
        data = _load_json(path, kinid.ModelFileError)
        if not isinstance(data, dict) or not isinstance(data.get("frames"), list):
            raise kinid.ModelFileError('expected {"name": ..., "frames": [...]}', path=path)
        frames = [
            kinid.FrameSpec(
                name=frame["name"],
                parent=frame.get("parent"),
                pos=frame.get("pos", [0.0, 0.0, 0.0]),
                quat=frame.get("quat", [1.0, 0.0, 0.0, 0.0]),
                joints=[
                    kinid.JointSpec(
                        name=joint["name"],
                        type=joint["type"],
                        axis=joint.get("axis", [0.0, 0.0, 1.0]),
                        pos=joint.get("pos", [0.0, 0.0, 0.0]),
                    )
                    for joint in frame.get("joints", [])
                ],
            )
            for frame in data["frames"]
        ]
        return kinid.ModelSpec(name=data.get("name", path.stem), frames=frames, source=str(path))

    def write(self, model: kinid.KinematicModel, path: Path) -> None:
        spec = model.to_spec()
        frames = [
            {
                "name": frame.name,
                "parent": frame.parent,
                "pos": frame.pos.tolist(),
                "quat": frame.quat.tolist(),
                "joints": [
                    {
                        "name": joint.name,
                        "type": joint.type,
                        "axis": joint.axis.tolist(),
                        "pos": joint.pos.tolist(),
                    }
                    for joint in frame.joints
                ],
            }
            for frame in spec.frames
        ]
        atomic_write_text(path, json.dumps({"name": spec.name, "frames": frames}, indent=1))


@kinid.hookimpl
def register_recording_formats(register):
    register(PosesJson)


@kinid.hookimpl
def register_model_formats(register):
    register(ChainJson)
