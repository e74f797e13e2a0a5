"""A Franka Panda calibrated end to end, as an integrator types it (docs/guide/calibration.md).

The truth is example-robot-data's Panda (``panda_description/urdf/panda.urdf``) with every joint
axis tilted 0.5° and every joint point moved 2 mm (:func:`kinid.tools.simulate.perturb`), its
readings' zero offsets uniform in ±1°. The recording is what
``ros2 bag record -o cal /joint_states /tracker/point /tf`` writes (a rosbag2 directory, sqlite3):

- the arm dwells 1 s at each of ``--poses`` configurations
  (:func:`kinid.tools.calibration_sim.joint_space_samples`, visited nearest first) and moves
  between them on minimum-jerk profiles (peak speed 1 rad/s), the gripper held open;
- ``/joint_states`` at 100 Hz on the robot's clock: every joint of the URDF, both fingers
  included (``panda_finger_joint2`` is a ``<mimic>`` of ``panda_finger_joint1``);
- ``/tracker/point``: a laser tracker's ``geometry_msgs/PointStamped`` of a reflector on
  ``panda_link8``, 0.05 mm noise per axis, at 50 Hz the whole time, stamped on the tracker PC's
  clock, which lags the robot's by ``--time-offset-ms``; the tracker stands at an unknown place;
- ``/tf``: the robot's own tree as ``robot_state_publisher`` publishes it (the file's model at
  the raw readings, each link in its parent's frame), with every joint state.

Then it runs, in a scratch directory and through the venv's ``kinid``, exactly what the user
types (``kinid data cal``, ``kinid identify --robot panda.urdf --data cal --map
/tracker/point=panda_link8 --out cal-run``, ``kinid show cal-run``), prints their output, and
measures: the held-out 3D RMS of the reflector on 500 new configurations, predicted from the raw
readings by the file's model (with its best registration and reflector, fitted on the dwells)
and by the calibrated URDF (with the run's registration), against the measurements and the
truth, beside the noise floor (√3 × 0.05 mm); the joint lines at the raw zero against the truth
(:func:`kinid.tools.evaluate.compare_joints`); the offsets and the time offset found against
the true ones; the identify wall time in reference units (``--reference-s``, from
``python /work/shared/bench/machine_speed.py`` on the same machine).

Run: ``python benchmarks/panda_walkthrough.py [--poses 50] [--seed 0] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import kinid  # noqa: E402
from kinid.geometry import np_matrix_to_quat  # noqa: E402
from kinid.identify.uncertainty.joint_geometry import joint_geometry  # noqa: E402
from kinid.tools.calibration_sim import joint_space_samples  # noqa: E402
from kinid.tools.evaluate import compare_joints  # noqa: E402
from kinid.tools.simulate import perturb, random_rotation  # noqa: E402

FLANGE = "panda_link8"
FINGER = "panda_finger_joint1"
NOISE_MM = 0.05
JOINT_HZ = 100.0
TRACKER_HZ = 50.0
DWELL_S = 1.0
PEAK_SPEED = 1.0
"""rad/s, the largest joint speed of a move between dwells."""
HELD_OUT = 500


def panda_urdf() -> Path:
    """example-robot-data's Panda (the ``test`` extra installs it)."""
    for entry in importlib.metadata.files("example-robot-data") or []:
        if str(entry).endswith("panda_description/urdf/panda.urdf"):
            return Path(str(entry.locate()))
    raise SystemExit("example-robot-data is not installed: pip install -e '.[test]'")


def moving_joints(urdf: Path) -> list[tuple[str, str, str]]:
    """``(joint, parent link, child link)`` of every joint that is not fixed (tf's /tf part)."""
    root = ET.parse(urdf).getroot()
    return [
        (j.get("name"), j.find("parent").get("link"), j.find("child").get("link"))
        for j in root.iter("joint")
        if j.get("type") != "fixed"
    ]


def timeline(q: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, list, np.ndarray]:
    """The dwells in nearest-first order and the motion through them.

    Returns ``(order, segments, dwell_q)``: ``segments`` lists ``(t0, t1, qa, qb)`` (a dwell when
    ``qa is qb``), ``dwell_q`` the configurations in visiting order.
    """
    left = list(range(len(q)))
    order = [left.pop(int(rng.integers(len(left))))]
    while left:
        near = min(left, key=lambda k: np.abs(q[k] - q[order[-1]]).max())
        left.remove(near)
        order.append(near)
    dwell_q = q[order]
    segments, t = [], 0.0
    for k, here in enumerate(dwell_q):
        segments.append((t, t + DWELL_S, here, here))
        t += DWELL_S
        if k + 1 < len(dwell_q):
            ahead = dwell_q[k + 1]
            seconds = max(1.0, 1.875 * np.abs(ahead - here).max() / PEAK_SPEED)
            segments.append((t, t + seconds, here, ahead))
            t += seconds
    return np.asarray(order), segments, dwell_q


def configuration(segments: list, times: np.ndarray) -> np.ndarray:
    """``(len(times), n_dof)`` the true configuration along the timeline (minimum jerk)."""
    starts = np.array([s[0] for s in segments])
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segments) - 1)
    out = np.empty((times.size, segments[0][2].size))
    for k in np.unique(index):
        t0, t1, qa, qb = segments[k]
        at = index == k
        s = np.clip((times[at] - t0) / (t1 - t0), 0.0, 1.0)[:, None]
        out[at] = qa + (qb - qa) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    return out


def in_dwell(segments: list, times: np.ndarray) -> np.ndarray:
    """Whether each time lies inside a dwell (away from its ends by a tenth of a second)."""
    inside = np.zeros(times.size, dtype=bool)
    for t0, t1, qa, qb in segments:
        if qa is qb:
            inside |= (times > t0 + 0.1) & (times < t1 - 0.1)
    return inside


def write_bag(path: Path, nominal, urdf: Path, truth: dict) -> dict:
    """The rosbag2 directory ``path`` (sqlite3) as ``ros2 bag record`` writes it."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    end = truth["segments"][-1][1]
    joint_t = np.arange(0.0, end, 1.0 / JOINT_HZ)
    raw = configuration(truth["segments"], joint_t) - truth["offsets"]
    tracker_t = np.arange(0.0, end, 1.0 / TRACKER_HZ)
    rng = np.random.default_rng([truth["seed"], 2])
    q_tracked = configuration(truth["segments"], tracker_t)
    points = reflector(truth, q_tracked) + rng.normal(0.0, 1e-3 * NOISE_MM, (tracker_t.size, 3))
    names = nominal.joint_names + ["panda_finger_joint2"]  # the Panda's JointState: all joints
    finger = nominal.joint_names.index(FINGER)
    positions = np.c_[raw, raw[:, finger]]  # the mimic follower: multiplier 1, offset 0
    joints = moving_joints(urdf)
    links = sorted({link for _, parent, child in joints for link in (parent, child)})
    with torch.no_grad():  # robot_state_publisher: the file's model at the raw readings
        world = {
            name: pose.double().numpy()
            for name, pose in nominal(torch.tensor(raw), frames=links).items()
        }
    start = 1_700_000_000.0  # the bag's clock (the robot's)

    def header(t: float, frame: str):
        stamp = types["builtin_interfaces/msg/Time"](
            sec=int(t), nanosec=int(round((t % 1) * 1e9)) % 1_000_000_000
        )
        return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    messages = []
    for k, t in enumerate(joint_t):
        state = types["sensor_msgs/msg/JointState"](
            header=header(start + t, ""),
            name=names,
            position=positions[k].copy(),
            velocity=np.array([]),
            effort=np.array([]),
        )
        messages.append((start + t, "/joint_states", state))
        transforms = []
        for _, parent, child in joints:
            local = np.linalg.solve(world[parent][k], world[child][k])
            w, x, y, z = np_matrix_to_quat(local[:3, :3])
            transform = types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](*local[:3, 3]),
                rotation=types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            )
            transforms.append(
                types["geometry_msgs/msg/TransformStamped"](
                    header=header(start + t, parent), child_frame_id=child, transform=transform
                )
            )
        messages.append((start + t, "/tf", types["tf2_msgs/msg/TFMessage"](transforms=transforms)))
    lag = 1e-3 * truth["time_offset_ms"]
    for k, t in enumerate(tracker_t):  # taken at t on the robot's clock, stamped t - lag
        point = types["geometry_msgs/msg/PointStamped"](
            header=header(start + t - lag, "tracker"),
            point=types["geometry_msgs/msg/Point"](*points[k]),
        )
        messages.append((start + t, "/tracker/point", point))
    msgtypes = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/tracker/point": "geometry_msgs/msg/PointStamped",
        "/tf": "tf2_msgs/msg/TFMessage",
    }
    with Writer(path, version=8) as writer:
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=store)
            for topic, msgtype in msgtypes.items()
        }
        for received, topic, message in sorted(messages, key=lambda m: m[0]):
            data = store.serialize_cdr(message, msgtypes[topic])
            writer.write(connections[topic], int(round(received * 1e9)), data)
    dwell = in_dwell(truth["segments"], tracker_t)
    finger_raw = raw[:, finger]
    return {
        "messages": len(messages),
        "seconds": end,
        "dwell_raw": configuration(truth["segments"], tracker_t[dwell]) - truth["offsets"],
        "dwell_points": points[dwell],
        "finger_raw": float(finger_raw[0]),
    }


def reflector(truth: dict, q: np.ndarray) -> np.ndarray:
    """``(m, 3)`` where the reflector truly is in the tracker's frame at configurations ``q``."""
    with torch.no_grad():
        link = truth["model"](torch.tensor(q), frames=[FLANGE])[FLANGE].double().numpy()
    return (truth["registration"] @ link @ truth["tracker"])[:, :3, 3]


def fit_registration(model, raw: np.ndarray, measured: np.ndarray, frame: str) -> tuple:
    """The file's model at the raw readings: its best registration and reflector point.

    Alternates the rigid fit (Kabsch) of the predicted reflector to the measured one and the
    linear least-squares reflector point on ``frame``, as kinid's calibration start does.
    """
    with torch.no_grad():
        link = model(torch.tensor(raw), frames=[frame])[frame].double().numpy()
    c = np.zeros(3)
    registration = np.eye(4)
    for _ in range(200):
        predicted = link[:, :3, :3] @ c + link[:, :3, 3]
        a, b = predicted - predicted.mean(0), measured - measured.mean(0)
        u, _, vt = np.linalg.svd(a.T @ b)
        d = np.sign(np.linalg.det(vt.T @ u.T))
        rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
        registration[:3, :3] = rotation
        registration[:3, 3] = measured.mean(0) - rotation @ predicted.mean(0)
        # measured = R (L_R c + L_t) + t: linear in c
        lhs = (rotation @ link[:, :3, :3]).reshape(-1, 3)
        rhs = (measured - link[:, :3, 3] @ rotation.T - registration[:3, 3]).reshape(-1)
        moved = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
        if np.abs(moved - c).max() < 1e-10:
            c = moved
            break
        c = moved
    return registration, c


def predict(model, raw: np.ndarray, registration: np.ndarray, point, frame: str) -> np.ndarray:
    """``(m, 3)`` the reflector in the tracker's frame: ``frame``'s pose at the raw readings."""
    with torch.no_grad():
        link = model(torch.tensor(raw), frames=[frame])[frame].double().numpy()
    world = link[:, :3, :3] @ point + link[:, :3, 3]
    return world @ registration[:3, :3].T + registration[:3, 3]


def rms_mm(a: np.ndarray, b: np.ndarray) -> float:
    return 1e3 * math.sqrt(np.mean(np.sum((a - b) ** 2, axis=1)))


def kinid_command(args: list[str], cwd: Path) -> tuple[str, float]:
    """Run ``kinid ARGS`` in ``cwd`` as a user would; print and return its output and seconds."""
    kinid_bin = Path(sys.executable).with_name("kinid")
    print(f"\n$ kinid {' '.join(args)}", flush=True)
    began = time.perf_counter()
    done = subprocess.run(
        [str(kinid_bin), *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=os.environ.copy(),
    )
    seconds = time.perf_counter() - began
    output = done.stdout.replace("\r", "\n")
    print(output.rstrip())
    if done.returncode != 0:
        raise SystemExit(f"kinid {args[0]} failed (exit {done.returncode})")
    return output, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-offset-ms", type=float, default=8.0)
    parser.add_argument("--reference-s", type=float, help="machine_speed.py's reference_s")
    parser.add_argument("--keep", type=Path, help="work in this directory and keep it")
    args = parser.parse_args()
    urdf = panda_urdf()
    nominal = kinid.load_robot(urdf)
    model = perturb(nominal, 0.5, 2.0, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    finger = nominal.joint_names.index(FINGER)
    arm = [k for k in range(nominal.n_dof) if k != finger]
    q = joint_space_samples(model, args.poses, rng)
    q[:, finger] = 0.035  # the gripper held open
    offsets = np.zeros(nominal.n_dof)
    offsets[arm] = np.radians(rng.uniform(-1.0, 1.0, size=len(arm)))
    registration = random_rotation(rng, 180.0)
    registration[:3, 3] = rng.uniform(-1.0, 1.0, size=3) + np.array([2.5, 0.0, 0.5])
    tracker = np.eye(4)  # the reflector on the flange adapter, 2-5 cm from panda_link8
    direction = rng.normal(size=3)
    tracker[:3, 3] = rng.uniform(0.02, 0.05) * direction / np.linalg.norm(direction)
    _, segments, _ = timeline(q, rng)
    truth = {
        "model": model,
        "offsets": offsets,
        "registration": registration,
        "tracker": tracker,
        "segments": segments,
        "seed": args.seed,
        "time_offset_ms": args.time_offset_ms,
    }
    work = args.keep or Path(tempfile.mkdtemp(prefix="panda-walkthrough-"))
    if work.exists() and args.keep:
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(urdf, work / "panda.urdf")
    began = time.perf_counter()
    written = write_bag(work / "cal", nominal, urdf, truth)
    print(
        f"wrote {work / 'cal'}: {written['messages']} messages over {written['seconds']:.0f} s "
        f"({args.poses} dwells) in {time.perf_counter() - began:.1f} s",
        flush=True,
    )

    kinid_command(["data", "cal"], work)
    identify_args = ["identify", "--robot", "panda.urdf", "--data", "cal"]
    identify_args += ["--map", f"/tracker/point={FLANGE}", "--out", "cal-run"]
    _, seconds = kinid_command(identify_args, work)
    kinid_command(["show", "cal-run"], work)

    report = json.loads((work / "cal-run" / "report.json").read_text())
    calibrated = kinid.load_robot(work / "cal-run" / "identified.urdf")
    held_rng = np.random.default_rng([args.seed, 7])
    q_new = joint_space_samples(model, HELD_OUT, held_rng)
    q_new[:, finger] = 0.035
    raw_new = q_new - offsets
    true_new = reflector(truth, q_new)
    measured_new = true_new + held_rng.normal(0.0, 1e-3 * NOISE_MM, size=true_new.shape)
    fitted = fit_registration(nominal, written["dwell_raw"], written["dwell_points"], FLANGE)
    before = predict(nominal, raw_new, *fitted, FLANGE)
    after = predict(
        calibrated, raw_new, np.array(report["registration"]), np.zeros(3), f"{FLANGE}__tracker"
    )
    floor = math.sqrt(3) * NOISE_MM
    print("\n## measured")
    print(f"held-out reflector RMS on {HELD_OUT} new configurations, from the raw readings:")
    print(
        f"  file's model (best registration and reflector on the dwells): "
        f"{rms_mm(before, measured_new):.3f} mm vs measured, {rms_mm(before, true_new):.3f} mm "
        "vs truth"
    )
    print(
        f"  calibrated URDF (the run's registration): {rms_mm(after, measured_new):.3f} mm vs "
        f"measured, {rms_mm(after, true_new):.3f} mm vs truth"
    )
    print(f"  noise floor: sqrt(3) x {NOISE_MM} mm = {floor:.3f} mm")

    framed = model.__class__(model.to_spec())
    tracked = {FLANGE: framed.add_tracker(FLANGE, pos=tracker[:3, 3], quat=[1.0, 0, 0, 0])}
    true_joints = joint_geometry(framed, tracked, registration, torch.tensor(offsets))
    errors = compare_joints(report, {"joints": true_joints})
    print("joint lines at the raw zero vs truth (axis deg, line mm; std):")
    for name, sides in errors.items():
        error = sides.get("parent")
        if error is None:
            print(f"  {name}: not compared")
            continue
        std = report["joints"][name]["std"]
        print(
            f"  {name}: {error['axis_deg']:.4f} deg ({std['axis_in_parent_deg']:.4f}), "
            f"{error['line_mm']:.3f} mm ({std['point_in_parent_mm']:.3f})"
        )
    print("reading offsets found (a gauge's: they trade with the lines below) vs true:")
    for name, entry in report["joint_readings"]["coordinates"].items():
        k = nominal.joint_names.index(name)
        if "offset_deg" in entry:
            std = entry.get("offset_std_deg")
            print(
                f"  {name}: {entry['offset_deg']:+.4f} ± {std if std is not None else 'inf'} deg"
                f" (true {math.degrees(offsets[k]):+.4f})"
            )
        else:
            print(f"  {name}: {entry.get('offset_mm')} mm ± {entry.get('offset_std_mm')} (true 0)")
    for stream, entry in (report.get("time_offsets") or {}).items():
        print(
            f"time offset {stream}: {entry['offset_ms']:+.3f} ± {entry['std_ms']:.2g} ms "
            f"(true {args.time_offset_ms:+.2f})"
        )
    threads = torch.get_num_threads()
    line = f"identify wall time: {seconds:.1f} s on {os.cpu_count()} cores ({threads} threads)"
    if args.reference_s:
        line += f", {seconds / args.reference_s:.2f} R (reference_s {args.reference_s})"
    print(line)
    if not args.keep:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
