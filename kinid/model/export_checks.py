"""kinid's own checks of every export: the joint hooks' results, then the file read back by kinid.

Before anything is written, the writers get each joint's URDF steps and MJCF elements through
:func:`urdf_steps` and :func:`mjcf_joints`: a step of a kind the writer cannot write fully
(:class:`kinid.model.export_steps.UnwritableKindError`), a malformed result, or fewer or more
coordinates than the joint has, is an :class:`~kinid.errors.ExportError` naming the joint, its
type and the plugin that registered that type (the writer adds the body).

After the file is written, and before it replaces its target, :func:`reread_fk_error` reads it with
kinid's own reader and compares its forward kinematics with the exported model's over a few
random configurations of *every* DOF (:func:`configurations`): plugin joints of any number of
DOF, balls, and floating bodies at random poses included, as MuJoCo's compiler tests its XML
writer by reloading what it saved. The consumers' checks (:mod:`kinid.model.consumers`: MuJoCo,
yourdfpy) come after it; they cannot see what a consumer reads differently but quietly (yourdfpy
reads a URDF ``planar`` joint as a fixed one).

A joint's coordinates are matched to the joints kinid reads back by the hooks' own rule
(:mod:`kinid.model.export_steps`): the ``k``-th URDF step of joint ``J`` is the URDF joint ``J``
(``k = 0``) or ``J__{k+1}``, and its moving steps without ``mimic`` take ``J``'s columns in
order; MJCF elements are matched by their ``name`` attribute.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from kinid.errors import ExportError
from kinid.geometry import np_quat_to_matrix
from kinid.model.export_steps import (
    MJCF_COLUMNS,
    URDF_MOVING,
    MjcfJoint,
    UnwritableKindError,
    UrdfStep,
)
from kinid.model.joint_type import ROTATION, TRANSLATION, JointType

__all__ = [
    "urdf_steps",
    "mjcf_joints",
    "joint_label",
    "configurations",
    "reread_fk_error",
    "CONFIGURATIONS",
    "RANGE",
]

CONFIGURATIONS = 4
"""Random configurations each export is checked at, besides ``qpos0``."""
RANGE = {ROTATION: np.pi, TRANSLATION: 1.0}
"""Half-width of the range a DOF is drawn from around its ``qpos0``-nearest point (radians,
metres), within its limits: the whole range where unlimited or limited wider."""
_JOINT_TYPES_HOOK = "register_joint_types"


def joint_label(joint: JointType) -> str:
    """``joint 'wrist' (type 'universal' of plugin 'cardan' (distribution kinid-cardan 0.1))``."""
    from kinid.plugins.manager import load_plugins

    pm = load_plugins()
    registry = pm.registries[_JOINT_TYPES_HOOK]
    owner = registry.owner(joint.type_name)
    cls = type(joint)
    if owner is None or registry.get(joint.type_name) is not cls:
        where = f"class {cls.__module__}.{cls.__qualname__}, which no loaded plugin registers"
    else:
        where = pm.plugin_label(owner)
    return f"joint {joint.name!r} (type {joint.type_name!r} of {where})"


def _unwritable(joint: JointType, hook: str, exc: UnwritableKindError) -> ExportError:
    return ExportError(
        f"{joint_label(joint)}: its {hook}() made a joint of {exc.format} type {exc.kind!r}, "
        f"which the {exc.format} writer cannot write fully; it writes {', '.join(exc.valid)}"
    )


def _columns_error(joint: JointType, hook: str, count: int, what: str) -> ExportError:
    return ExportError(
        f"{joint_label(joint)}: its {hook}() writes {what} taking {count} coordinate(s), but "
        f"the joint has {joint.ndof}; each coordinate needs its own (a step that follows "
        "another joint has a mimic)"
    )


def urdf_steps(joint: JointType) -> tuple[list[UrdfStep], np.ndarray]:
    """``joint.to_urdf()``, checked: steps of kinds the writer writes, one per coordinate.

    Raises:
        ExportError: The joint has no URDF form (its own message), or its hook made a step the
            URDF writer cannot write fully, returned something else than ``(steps, (4, 4)
            tail)``, or moving steps for more or fewer coordinates than the joint has; the
            message names the joint, its type and the plugin that registered the type.
    """
    try:
        result = joint.to_urdf()
    except UnwritableKindError as exc:
        raise _unwritable(joint, "to_urdf", exc) from exc
    try:
        steps, tail = result
        steps = list(steps)
        tail = np.asarray(tail, dtype=np.float64)
    except (TypeError, ValueError):
        steps, tail = [None], np.zeros(0)
    shapes_ok = all(isinstance(s, UrdfStep) and np.shape(s.origin) == (4, 4) for s in steps)
    if not shapes_ok or tail.shape != (4, 4):
        raise ExportError(
            f"{joint_label(joint)}: its to_urdf() returned {type(result).__name__}; expected "
            "(list of UrdfStep with (4, 4) origins, (4, 4) tail transform)"
        )
    moving = sum(s.type in URDF_MOVING and s.mimic is None for s in steps)
    if not joint.floating and moving != joint.ndof:
        raise _columns_error(joint, "to_urdf", moving, "URDF joints")
    return steps, tail


def mjcf_joints(joint: JointType) -> list[MjcfJoint]:
    """``joint.to_mjcf()``, checked: elements of types MuJoCo has, taking every coordinate.

    Raises:
        ExportError: The joint has no MJCF form (its own message), or its hook made an element
            of a type MuJoCo does not have, returned something else than a list of
            :class:`MjcfJoint`, or elements for more or fewer coordinates than the joint has;
            the message names the joint, its type and the plugin that registered the type.
    """
    try:
        elements = joint.to_mjcf()
    except UnwritableKindError as exc:
        raise _unwritable(joint, "to_mjcf", exc) from exc
    if not isinstance(elements, list | tuple) or not all(
        isinstance(e, MjcfJoint) for e in elements
    ):
        raise ExportError(
            f"{joint_label(joint)}: its to_mjcf() returned {type(elements).__name__}; expected a "
            "list of MjcfJoint"
        )
    taken = sum(MJCF_COLUMNS[e.attrs.get("type", "hinge")] for e in elements)
    if not joint.floating and taken != joint.ndof:
        raise _columns_error(joint, "to_mjcf", taken, "MJCF joints")
    return list(elements)


def _written(joint: JointType, fmt: str) -> list[tuple[str, int]]:
    """``(name in the file, coordinates it takes)`` of each written joint taking any, in order."""
    if fmt == "URDF":
        steps, _tail = urdf_steps(joint)
        return [
            (joint.name if k == 0 else f"{joint.name}__{k + 1}", 1)
            for k, step in enumerate(steps)
            if step.type in URDF_MOVING and step.mimic is None
        ]
    out = []
    for element in mjcf_joints(joint):
        count = MJCF_COLUMNS[element.attrs.get("type", "hinge")]
        if count:
            out.append((element.attrs.get("name", joint.name), count))
    return out


def configurations(model, count: int = CONFIGURATIONS, seed: int = 0) -> torch.Tensor:
    """``qpos0`` and ``count`` random configurations of every DOF, ``(count + 1, n_dof)``.

    Each DOF is drawn uniformly within its limits, over at most ``±RANGE`` of its kind (π for an
    angle, 1 m for a length) around the point of its range nearest 0, so that an unlimited DOF
    (or one limited to ±1e16, as some URDFs write "unlimited") gets a sensible range.
    """
    rng = np.random.default_rng(seed)
    ranges = model.joint_ranges().numpy()
    half = np.full(model.n_dof, np.pi)
    for name, joint in model.joints().items():
        columns = list(model.joint_columns(name))
        if columns:
            half[columns] = [RANGE.get(kind, np.pi) for kind in joint.dof_kinds()]
    centre = np.clip(0.0, ranges[:, 0], ranges[:, 1])
    lo = np.maximum(ranges[:, 0], centre - half)
    hi = np.minimum(ranges[:, 1], centre + half)
    rows = rng.uniform(lo, hi, size=(count, model.n_dof))
    qpos0 = model.qpos0().numpy()[None, :]
    return torch.tensor(np.concatenate([qpos0, rows]), dtype=torch.float64)


def _random_poses(rng: np.random.Generator, m: int) -> torch.Tensor:
    pose = np.tile(np.eye(4), (m, 1, 1))
    pose[:, :3, :3] = np_quat_to_matrix(rng.normal(size=(m, 4)))
    pose[:, :3, 3] = rng.uniform(-1.0, 1.0, size=(m, 3))
    return torch.tensor(pose, dtype=torch.float64)


def _read(path: Path, fmt: str, model):
    """The file as kinid reads it, built as a model of ``model``'s class."""
    if fmt == "URDF":
        from kinid.model.formats.urdf_reader import read_urdf

        return type(model)(read_urdf(path))
    from kinid.model.formats.mjcf_reader import read_mjcf

    return type(model)(read_mjcf(path))


def _their_q(model, again, fmt: str, q: torch.Tensor) -> torch.Tensor:
    """``q`` of ``model`` as the coordinates of ``again`` (the file read back)."""
    out = again.qpos0().repeat(q.shape[0], 1)
    again_joints = again.joints()
    covered: set[int] = set()
    for name, joint in model.joints().items():
        columns = model.joint_columns(name)
        start = 0
        for written, count in _written(joint, fmt) if columns else ():
            theirs = again.joint_columns(written) if written in again_joints else ()
            if len(theirs) != count:
                raise ExportError(
                    f"{joint_label(joint)}: kinid reads back {len(theirs)} coordinate(s) of "
                    f"the {fmt} joint {written!r}, which should take {count} of its own"
                )
            out[:, list(theirs)] = q[:, list(columns[start : start + count])]
            covered.update(theirs)
            start += count
    extra = [again.joint_names[c] for c in range(again.n_dof) if c not in covered]
    if extra:
        raise ExportError(
            f"kinid reads coordinates the model has not back from the {fmt} file: "
            + ", ".join(extra[:5])
        )
    return out


def _difference(ours: dict, theirs: dict, names: list[str], base: str | None) -> dict[str, float]:
    if base is not None:
        ours_base, theirs_base = torch.linalg.inv(ours[base]), torch.linalg.inv(theirs[base])
        ours = {n: ours_base @ ours[n] for n in names}
        theirs = {n: theirs_base @ theirs[n] for n in names}
    out = {n: float((ours[n] - theirs[n]).abs().max()) for n in names}
    return {n: d if d == d else float("inf") for n, d in out.items()}  # NaN: as bad as it gets


def reread_fk_error(
    path: str | Path, model, fmt: str, q: torch.Tensor, base: str | None = None
) -> tuple[float, str | None]:
    """Largest FK difference between ``path`` as kinid reads it and ``model``, and where.

    Every coordinate of ``q`` is given to both (mapped to the joints written for it); floating
    bodies are compared at their poses in the file, then at random poses.

    Args:
        path: The exported file.
        model: The (float64) model it was written from.
        fmt: ``URDF`` or ``MJCF``: the reader to use.
        q: ``(m, n_dof)`` configurations of ``model``.
        base: The model's frame that is the file's root link, when not the world (URDF
            ``floating_base="root"``): poses are then compared relative to it.

    Returns:
        ``(difference, frame)``: the largest difference of a pose (metres, rotation-matrix
        entries) over the frames and configurations, and the frame that shows it (None when
        no frame is compared).

    Raises:
        KinidError: kinid does not read the file back (a reader's error), or reads its joints
            with other coordinates than the model's (an ExportError).
    """
    again = _read(Path(path), fmt, model)
    theirs_q = _their_q(model, again, fmt, q)
    known = set(again.frame_names)
    names = [n for n in model.frame_names if n in known]
    missing = [n for n in model.frame_names if n not in known and n != "world"]
    if missing and base is None:
        raise ExportError(f"kinid reads back no frames {', '.join(missing[:5])} of the model")
    with torch.no_grad():
        diffs = _difference(model.forward(q), again.forward(theirs_q), names, base)
        floating = [b for b in model.floating_bodies() if b in again.floating_bodies()]
        if floating:
            rng = np.random.default_rng(1)
            poses = {b: _random_poses(rng, q.shape[0]) for b in floating}
            moved = _difference(
                model.forward(q, poses), again.forward(theirs_q, poses), names, base
            )
            diffs = {n: max(diffs[n], moved[n]) for n in names}
    if not diffs:
        return 0.0, None
    worst = max(diffs, key=lambda n: diffs[n])
    return diffs[worst], worst
