"""pytorch-kinematics interop: a pk ``Chain`` as a learnable model, and a model as a pk ``Chain``.

pytorch-kinematics (pk) is the chain library kinid builds on for users' pipelines: it reads URDF,
MJCF and SDF, and has Jacobians and IK. :func:`from_pk_chain` takes a ``pytorch_kinematics.Chain``
and gives a :class:`kinid.KinematicModel` whose FK is pk's, with learnable geometry;
:func:`to_pk_chain` gives a pk ``Chain`` with a model's (identified) geometry, built from float64
transforms (pk's own URDF reader parses origins in float32, which costs ~1e-7 m).

:func:`from_pk_chain` is in :mod:`kinid.model.pk_import` (it builds a model; this module is used
by one).

pk's frame ``F`` is at ``parent · link.offset · joint.offset · M(q)`` with ``M`` a rotation or
translation about the joint's unit axis; pk has no ``ref``, no joint position on the axis, no
mimic, ball or floating joint, and one joint per frame. So:

- :func:`from_pk_chain` makes each pk frame a frame of kinid with the fixed transform
  ``link.offset · joint.offset`` and pk's joint (revolute / prismatic, its limits) at the origin.
  Joint columns follow kinid's tree order; :func:`pk_joint_values` maps kinid's q to pk's.
- :func:`to_pk_chain` writes each kinid joint as the plain joints its plugin gives for URDF
  (:meth:`kinid.JointType.to_urdf`, which bakes ``ref`` and ``pos`` into origins), with helper
  frames ``F__J`` between them and ``F`` last, as the URDF writer names its helper links. A
  mimic joint becomes a pk joint of its own, to be given ``m·q_leader + o``
  (:func:`pk_joint_values` does it). A floating joint becomes a fixed one at the body's pose in
  the model (kinid's FK without root poses); pk's poses of that body's subtree are then relative
  to it, the floating body's measured pose applied on top. Ball joints are refused, as in URDF.
"""

from __future__ import annotations

import numpy as np
import torch

from kinid.errors import ExportError
from kinid.model.export_checks import urdf_steps
from kinid.model.formats.urdf_writer import frame_steps, root_link
from kinid.model.spec import FrameSpec

__all__ = ["to_pk_chain", "pk_joint_values"]


def to_pk_chain(model, dtype: torch.dtype | None = None, device: str | torch.device | None = None):
    """A ``pytorch_kinematics.Chain`` with the model's current geometry (see the module).

    Args:
        model: A :class:`kinid.KinematicModel`.
        dtype: The chain's dtype; the model's by default.
        device: The chain's device; the model's by default.

    Returns:
        A pk chain whose frame ``F`` has the pose of the model's frame ``F`` for the same joint
        values (given to pk by :func:`pk_joint_values`).

    Raises:
        ExportError: A joint pk cannot express (a ball joint; names the body).
    """
    import pytorch_kinematics as pk

    spec = model.to_spec()
    root_name, root_frame = root_link(spec)
    root = pk.Frame(root_name, link=pk.Link(root_name), joint=pk.Joint(dtype=torch.float64))
    built = {root_name: root}
    poses = model.forward(model.qpos0())  # a floating body is fixed where the model has it
    for frame in spec.frames:
        if frame is root_frame:
            continue
        parent = built[frame.parent if frame.parent is not None else root_name]
        floating = any(model.joint(j.name).floating for j in frame.joints)
        if floating:
            fixed = poses[frame.name].detach().cpu().double().numpy()
            parent = root
            steps = [(f"{frame.name}__fixed", np.asarray(fixed), "fixed", None, None)]
        else:
            steps = _steps(model, frame)
        for k, (joint_name, origin, kind, axis, limits) in enumerate(steps):
            last = k == len(steps) - 1
            fname = frame.name if last else f"{frame.name}__{joint_name}"
            joint = pk.Joint(
                joint_name,
                offset=pk.Transform3d(matrix=torch.tensor(origin[None]), dtype=torch.float64),
                joint_type=kind,
                axis=None if axis is None else torch.tensor(axis, dtype=torch.float64),
                dtype=torch.float64,
                limits=limits,
            )
            child = pk.Frame(fname, link=pk.Link(fname), joint=joint)
            parent.add_child(child)
            parent = child
        built[frame.name] = parent
    chain = pk.Chain(root, dtype=torch.float64)
    return chain.to(dtype=dtype or model.dtype, device=device or model.device)


def _steps(model, frame: FrameSpec) -> list[tuple]:
    """``(joint name, origin, pk type, axis, limits)`` of each pk joint of a kinid frame."""
    for joint in frame.joints:  # pk drives each of its joints from one coordinate
        joint_steps, _tail = urdf_steps(model.joint(joint.name))
        moving = [step for step in joint_steps if step.type != "fixed"]
        if len(moving) > 1 or any(step.mimic is not None for step in joint_steps):
            raise ExportError(
                f"{model.name}: body {frame.name!r}: joint {joint.name!r} "
                f"({model.joint(joint.name).type_name}) needs several coupled joints, which "
                "pytorch-kinematics cannot drive from one coordinate each"
            )
    out = []
    for name, step, _attrs, _mimic in frame_steps(model, model.name, frame, np.eye(4)):
        kind = {"continuous": "revolute"}.get(step.type, step.type)
        if kind not in ("revolute", "prismatic", "fixed"):
            raise ExportError(
                f"{model.name}: body {frame.name!r}: joint {name!r} needs a {step.type} joint, "
                "which pytorch-kinematics does not have"
            )
        axis = None if kind == "fixed" else np.asarray(step.axis, dtype=np.float64)
        out.append((name, step.origin, kind, axis, step.limits))
    return out


def pk_joint_values(model, chain, q: torch.Tensor) -> torch.Tensor:
    """Pk's joint values (in ``chain.get_joint_parameter_names()`` order) for kinid's ``q``.

    Joints are matched by name; a mimic joint of the model gets ``m·q_leader + o``, a pk joint
    the model does not have (a helper of a multi-step joint type) 0.

    Args:
        model: A :class:`kinid.KinematicModel`.
        chain: A pk chain from :func:`to_pk_chain` or one :func:`from_pk_chain` read.
        q: ``(m, n_dof)`` or ``(n_dof,)`` coordinates of the model.
    """
    q = torch.as_tensor(q)
    single = q.ndim == 1
    rows = q.reshape(-1, model.n_dof)
    columns = {name: i for i, name in enumerate(model.joint_names)}
    out = torch.zeros(rows.shape[0], chain.n_joints, dtype=rows.dtype, device=rows.device)
    for k, name in enumerate(chain.get_joint_parameter_names()):
        mimic = model.mimic_of(name) if name in model.joints() else None
        if name in columns:
            out[:, k] = rows[:, columns[name]]
        elif mimic is not None:
            leader, gain, offset = mimic
            out[:, k] = gain * rows[:, columns[leader]] + offset
    return out[0] if single else out
