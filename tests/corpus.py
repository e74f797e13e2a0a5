"""Model files shipped by public pip packages, and what kinid does with each of them.

Used by ``tests/test_corpus.py`` (the slow group) and ``benchmarks/bench_corpus.py`` (the table in
``docs/guide/models.md``). The corpus is every MJCF file of the installed ``dm-control`` package
that MuJoCo compiles (its suite, locomotion walkers, props, test assets) and every URDF of the
installed ``example-robot-data`` package that yourdfpy reads; both are in the ``test`` extra. A
file the reference (MuJoCo, yourdfpy) refuses is counted as such and not held against kinid.

Each file goes through :func:`check_file`: load in kinid, forward kinematics against the reference
on random configurations, export to the same format, and the export's own checks: it compiles
(MuJoCo) or reads back (yourdfpy), its FK equals kinid's, and, for MJCF, the compiled physics
(total mass, body inertias, ``nq nv nu nsensor ngeom ntendon neq nkey``) equal the original's.
"""

from __future__ import annotations

import importlib.metadata
import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import torch
import yourdfpy

import kinid
from kinid.errors import KinidError

TOL = 1e-9
"""FK agreement asked of every loaded file (metres and rotation-matrix entries)."""
MASS_RTOL = 1e-9
"""Relative agreement of the export's compiled masses and inertias with the original's."""
SIZES = ("nq", "nv", "nu", "nsensor", "ngeom", "ntendon", "neq", "nkey", "nmesh", "nmat")


def _package_files(distribution: str, suffix: str) -> list[Path]:
    try:
        files = importlib.metadata.files(distribution) or []
    except importlib.metadata.PackageNotFoundError:
        return []
    return sorted(Path(str(f.locate())).resolve() for f in files if str(f).lower().endswith(suffix))


def corpus() -> list[tuple[str, Path]]:
    """``(package, file)`` of every candidate model file, in a stable order."""
    out = [("dm-control", p) for p in _package_files("dm-control", ".xml")]
    out += [("example-robot-data", p) for p in _package_files("example-robot-data", ".urdf")]
    return out


@dataclass
class Outcome:
    """What happened to one file; ``stage`` is the first step that failed (or ``ok``)."""

    package: str
    path: Path
    kind: str
    stage: str = "ok"
    detail: str = ""
    fk_error: float = math.nan
    export_fk_error: float = math.nan
    mass: float = math.nan
    export_mass: float = math.nan
    load_seconds: float = math.nan
    frames: int = 0
    dof: int = 0
    flags: dict[str, bool] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The file's path inside its package."""
        parts = self.path.parts
        for anchor in ("dm_control", "robots"):
            if anchor in parts:
                return "/".join(parts[parts.index(anchor) :])
        return self.path.name


def _mujoco_reference(path: Path) -> mujoco.MjModel | str:
    from kinid.model.consumers import compile_quietly

    try:
        return compile_quietly(path)
    except Exception as exc:  # noqa: BLE001 - every refusal is counted
        return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _yourdfpy_reference(path: Path) -> yourdfpy.URDF | str:
    from kinid.model.consumers import load_urdf

    try:
        return load_urdf(path)
    except KinidError as exc:
        return str(exc)


def random_q(model: kinid.KinematicModel, n: int, seed: int = 0) -> torch.Tensor:
    """``n`` configurations inside the joint ranges (within ±2 where unlimited), float64."""
    rng = np.random.default_rng(seed)
    ranges = model.joint_ranges().numpy()
    lo = np.where(np.isfinite(ranges[:, 0]), ranges[:, 0], -2.0)
    hi = np.where(np.isfinite(ranges[:, 1]), ranges[:, 1], 2.0)
    return torch.tensor(rng.uniform(lo, hi, size=(n, model.n_dof)), dtype=torch.float64)


def check_file(
    package: str, path: Path, workdir: Path, n: int = 8, identified: bool = False
) -> Outcome:
    """Load, compare, export and re-check one file (never raises).

    With ``identified``, the model's geometry is changed before the export as an identification
    would change it (:func:`_identify_like`), so that the export's edits are what is checked.
    """
    from kinid.model.consumers import mujoco_fk_error, urdf_fk_error

    kind = "mjcf" if path.suffix == ".xml" else "urdf"
    out = Outcome(package, path, kind)
    reference = _mujoco_reference(path) if kind == "mjcf" else _yourdfpy_reference(path)
    if isinstance(reference, str):
        out.stage, out.detail = "reference-refuses", reference
        return out
    try:
        start = time.perf_counter()
        model = kinid.load_robot(path)
        out.load_seconds = time.perf_counter() - start
    except KinidError as exc:
        out.stage, out.detail = "refused", str(exc).splitlines()[0]
        return out
    except Exception:  # noqa: BLE001
        out.stage, out.detail = "load-crash", traceback.format_exc(limit=-2).strip()
        return out
    out.frames, out.dof = len(model.frame_names), model.n_dof
    q = random_q(model, n)
    try:
        if kind == "mjcf":
            out.fk_error = mujoco_fk_error(path, model, q)
            out.mass = float(reference.body_mass.sum())
        else:
            out.fk_error = urdf_fk_error(path, model, q)
            out.mass = _urdf_mass(reference)
    except Exception:  # noqa: BLE001
        out.stage, out.detail = "fk-crash", traceback.format_exc(limit=-2).strip()
        return out
    if not out.fk_error <= TOL:
        out.stage, out.detail = "fk-differs", f"{out.fk_error:.3g}"
        return out
    if identified:
        _identify_like(model)
    suffix = "_identified" if identified else "_kinid"
    exported = workdir / (path.stem + suffix + (".xml" if kind == "mjcf" else ".urdf"))
    try:
        kinid.write_model(model, exported)
    except KinidError as exc:
        out.stage, out.detail = "export-refused", str(exc).splitlines()[0]
        return out
    except Exception:  # noqa: BLE001
        out.stage, out.detail = "export-crash", traceback.format_exc(limit=-2).strip()
        return out
    try:
        if kind == "mjcf":
            out.export_fk_error = mujoco_fk_error(exported, model, q)
            compiled = _compiled(exported)
            out.export_mass = float(compiled.body_mass.sum())
            out.flags = _physics_kept(reference, compiled)
        else:
            out.export_fk_error = urdf_fk_error(exported, model, q)
            again = _yourdfpy_reference(exported)
            out.export_mass = _urdf_mass(again) if not isinstance(again, str) else math.nan
            out.flags = {"mass": _close(out.mass, out.export_mass)}
            out.flags.update(_urdf_elements_kept(path, exported))
            out.flags["mjcf:masses"] = _urdf_masses_in_mjcf(model, reference, exported)
    except Exception as exc:  # noqa: BLE001
        out.stage, out.detail = "export-check", f"{type(exc).__name__}: {exc}".splitlines()[0]
        return out
    if not out.export_fk_error <= TOL:
        out.stage, out.detail = "export-fk-differs", f"{out.export_fk_error:.3g}"
    elif not all(out.flags.values()):
        out.stage = "physics-lost"
        out.detail = ", ".join(k for k, v in out.flags.items() if not v)
    return out


def _identify_like(model: kinid.KinematicModel, seed: int = 1) -> None:
    """Move every learnable parameter a little and add a tracker to every third body."""
    rng = np.random.default_rng(seed)
    with torch.no_grad():
        for param in model.parameters():
            param.add_(torch.tensor(rng.uniform(-0.02, 0.02, param.shape), dtype=param.dtype))
    bodies = [n for n in model.frame_names if model.frame_kind(n) in ("body", "link")]
    for body in bodies[::3]:
        model.add_tracker(body, pos=rng.uniform(-0.05, 0.05, 3))


def _compiled(path: Path) -> mujoco.MjModel:
    from kinid.model.consumers import compile_quietly

    return compile_quietly(path)


def _close(a: float, b: float) -> bool:
    return bool(abs(a - b) <= MASS_RTOL * max(abs(a), abs(b), 1e-300))


def _urdf_masses_in_mjcf(model, urdf: yourdfpy.URDF, exported: Path) -> bool:
    """The model exported to MJCF too (checked by MuJoCo on the way): every link's mass kept."""
    mjcf = exported.with_suffix(".xml")
    kinid.write_model(model, mjcf)
    compiled = _compiled(mjcf)
    for link in urdf.robot.links:
        if link.inertial is None or not link.inertial.mass or link.name == "world":
            continue
        body = mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_BODY, link.name)
        if body < 0 or not _close(float(compiled.body_mass[body]), float(link.inertial.mass)):
            return False
    return True


def _urdf_mass(urdf: yourdfpy.URDF) -> float:
    return float(
        sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None) or 0.0
    )


def _physics_kept(original: mujoco.MjModel, exported: mujoco.MjModel) -> dict[str, bool]:
    flags = {size: getattr(original, size) == getattr(exported, size) for size in SIZES}
    flags["mass"] = _close(float(original.body_mass.sum()), float(exported.body_mass.sum()))
    same_bodies = original.nbody == exported.nbody
    flags["inertia"] = same_bodies and bool(
        np.allclose(exported.body_inertia, original.body_inertia, rtol=MASS_RTOL, atol=0)
        and np.allclose(exported.body_mass, original.body_mass, rtol=MASS_RTOL, atol=0)
    )
    flags["ranges"] = original.njnt == exported.njnt and bool(
        np.allclose(exported.jnt_range, original.jnt_range, rtol=1e-12, atol=1e-12)
        and np.array_equal(exported.jnt_limited, original.jnt_limited)
    )
    return flags


def _urdf_elements_kept(original: Path, exported: Path) -> dict[str, bool]:
    """Every kind of element the original has (visuals, collisions, transmissions...) survives."""
    from lxml import etree

    def counts(path: Path) -> dict[str, int]:
        root = etree.parse(str(path)).getroot()
        out: dict[str, int] = {}
        for element in root.iter():
            if isinstance(element.tag, str) and element.tag in _URDF_KEPT:
                out[element.tag] = out.get(element.tag, 0) + 1
        return out

    before, after = counts(original), counts(exported)
    return {f"urdf:{tag}": after.get(tag, 0) >= n for tag, n in before.items()}


_URDF_KEPT = ("visual", "collision", "inertial", "transmission", "gazebo", "material", "mimic")
