"""The learnable, differentiable kinematic model.

:class:`KinematicModel` is built from a :class:`kinid.model.spec.ModelSpec` (by
:func:`kinid.model.building.build_tree`). Its learnable geometry — joint axes and positions
(owned by the joint-type plugins), fixed frame transforms and tracker offsets — are its
``parameters()``, stored in float64 so that no precision is lost between a file
and the model; ``.to(torch.float32)`` / ``.to("cuda")`` work as on any module.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from kinid.errors import DuplicateNameError, UnknownNameError
from kinid.model import kernel
from kinid.model.building import JointSlot, build_tree, model_spec
from kinid.model.frame_names import resolve_frame_name
from kinid.model.joint_type import AXES, POSITIONS, JointType
from kinid.model.outline import mimic_leader
from kinid.model.rigid import RigidTransform
from kinid.model.spec import FrameSpec, ModelSpec

__all__ = ["KinematicModel", "BODY_TRANSFORMS", "TRACKER_OFFSETS", "TRACKER"]

BODY_TRANSFORMS = "body_transforms"
"""Parameter group of the fixed transforms of bodies, links and sites."""
TRACKER_OFFSETS = "tracker_offsets"
"""Parameter group of the offsets of trackers added with :meth:`KinematicModel.add_tracker`."""
TRACKER = "tracker"
"""``FrameSpec.kind`` of a tracker frame."""


class KinematicModel(torch.nn.Module):
    """A kinematic tree whose geometry is learnable.

    Args:
        spec: The tree, e.g. from :func:`kinid.load_robot`.
        registry: Joint-type registry; defaults to the one the loaded plugins provide.

    Raises:
        ModelStructureError: Duplicate names, a parent that does not exist or comes later, a mimic
            joint whose leader is missing, a floating joint below the root.
        UnknownNameError: A joint type no plugin provides.
    """

    def __init__(self, spec: ModelSpec, registry=None) -> None:
        super().__init__()
        if registry is None:
            from kinid.plugins.manager import joint_types

            registry = joint_types()
        self.name = spec.name
        self.source = spec.source
        self.world_name = spec.world_name
        self._spec_attrs = dict(spec.attrs)
        tree = build_tree(spec, registry)
        self.frame_names: list[str] = tree.frame_names
        self._frames: list[FrameSpec] = tree.frames
        self._parents: list[int] = tree.parents
        self._frame_joints: list[list[JointSlot]] = tree.frame_joints
        self.frame_transforms = torch.nn.ModuleList(tree.transforms)
        self.joint_modules = torch.nn.ModuleList(tree.joints)
        self.joint_names: list[str] = tree.dof_names
        """Names of q's columns, in order (a multi-DOF joint contributes one name per DOF)."""
        self._joint_index: dict[str, int] = tree.joint_index
        self._joint_columns: dict[str, tuple[int, ...]] = tree.joint_columns
        self._frame_index: dict[str, int] = tree.frame_index
        self._floating = tree.floating_frames()
        """Indices of the frames a floating joint drives (fixed after construction)."""
        # follows .to(dtype/device) like the parameters, also in a model with no frames
        self.register_buffer("_anchor", torch.zeros((), dtype=torch.float64), persistent=False)

    @property
    def dtype(self) -> torch.dtype:
        """The floating-point type of the model's geometry (float64 unless converted)."""
        return self._anchor.dtype

    @property
    def device(self) -> torch.device:
        """The device of the model's geometry."""
        return self._anchor.device

    # --- construction ------------------------------------------------------------------------

    def add_tracker(
        self,
        body: str,
        name: str | None = None,
        pos: Iterable[float] = (0.0, 0.0, 0.0),
        quat: Iterable[float] = (1.0, 0.0, 0.0, 0.0),
    ) -> str:
        """Attach a tracker frame with a learnable fixed offset to ``body``.

        The tracker's pose appears in :meth:`forward`'s output under its name, and its offset is
        in the :data:`TRACKER_OFFSETS` parameter group.

        Args:
            body: The body (link) the tracker is rigidly attached to.
            name: Tracker frame name; defaults to ``"<body>__tracker"``.
            pos: Initial offset translation in the body frame.
            quat: Initial offset rotation (w, x, y, z).

        Returns:
            The tracker frame's name.
        """
        self._check_frame(body)
        name = name or f"{body}__tracker"
        if name in self._frame_index:
            raise DuplicateNameError("body", name, context=self.name)
        frame = FrameSpec(
            name=name,
            parent=body,
            pos=np.asarray(list(pos)),
            quat=np.asarray(list(quat)),
            kind=TRACKER,
        )
        index = len(self.frame_names)
        self._frame_index[name] = index
        self.frame_names.append(name)
        self._frames.append(frame)
        self._parents.append(self._frame_index[body])
        self.frame_transforms.append(
            RigidTransform(frame.pos, frame.quat).to(self.dtype).to(self.device)
        )
        self._frame_joints.append([])
        return name

    # --- queries -----------------------------------------------------------------------------

    @property
    def n_dof(self) -> int:
        """Number of columns of q."""
        return len(self.joint_names)

    def joint(self, name: str) -> JointType:
        """The joint module called ``name``."""
        if name not in self._joint_index:
            raise UnknownNameError("joint", name, self._joint_index, context=self.name)
        return self.joint_modules[self._joint_index[name]]

    def joints(self) -> dict[str, JointType]:
        """Every joint module by name, in tree order."""
        return {name: self.joint_modules[i] for name, i in self._joint_index.items()}

    def joint_columns(self, name: str) -> tuple[int, ...]:
        """Columns of q owned by joint ``name`` (empty for fixed, floating and mimic joints)."""
        self.joint(name)
        return self._joint_columns.get(name, ())

    def mimic_of(self, name: str) -> tuple[str, float, float] | None:
        """``(leader, multiplier, offset)`` when joint ``name`` mimics another joint, else None."""
        index = self._joint_index[self.joint(name).name]
        return mimic_leader(index, self._frame_joints, self._joint_columns)

    def parent(self, frame: str) -> str | None:
        """Name of a frame's parent (None at the world)."""
        index = self._parents[self._check_frame(frame)]
        return None if index < 0 else self.frame_names[index]

    def frame_kind(self, frame: str) -> str:
        """``body``, ``link``, ``site`` or ``tracker``."""
        return self._frames[self._check_frame(frame)].kind

    def frame_joint_names(self, frame: str) -> list[str]:
        """Names of the joints acting on ``frame``, in order."""
        slots = self._frame_joints[self._check_frame(frame)]
        return [self.joint_modules[s.module_index].name for s in slots]

    def floating_bodies(self) -> list[str]:
        """Root bodies that carry a free/floating joint."""
        return [self.frame_names[i] for i in sorted(self._floating)]

    def qpos0(self) -> Tensor:
        """Joint coordinates of the pose in the file (MuJoCo's ``qpos0``), shape ``(n_dof,)``."""
        out = torch.zeros(self.n_dof, dtype=torch.float64)
        for name, columns in self._joint_columns.items():
            if columns:
                out[list(columns)] = self.joint(name).qpos0()
        return out

    def joint_ranges(self) -> Tensor:
        """``(n_dof, 2)`` lower/upper limits of q; ``±inf`` where unlimited.

        Every joint's per-DOF limits (:meth:`kinid.JointType.dof_limits`), multi-DOF ones
        included.
        """
        out = torch.full((self.n_dof, 2), float("inf"), dtype=torch.float64)
        out[:, 0] = -float("inf")
        for name, columns in self._joint_columns.items():
            if not columns:
                continue  # a floating joint: measured poses drive it
            for column, limits in zip(columns, self.joint(name).dof_limits(), strict=True):
                if limits is not None:
                    out[column] = torch.tensor(limits, dtype=torch.float64)
        return out

    def resolve_frame(self, name: str) -> str:
        """The frame ``name`` addresses: its own name, or one qualified by a kind.

        ``body:``, ``link:``, ``site:`` or ``tracker:`` and a name (:mod:`kinid.model.frame_names`;
        a site named like a body is the frame ``site:NAME``, the bare name the body).

        Raises:
            UnknownNameError: No such frame (lists the model's frames).
        """
        found = resolve_frame_name(
            name, self._frame_index, lambda n: self._frames[self._frame_index[n]].kind
        )
        if found is None:
            raise UnknownNameError("body", name, self.frame_names, context=self.name)
        return found

    def _check_frame(self, name: str) -> int:
        return self._frame_index[self.resolve_frame(name)]

    # --- parameter groups --------------------------------------------------------------------

    def parameter_groups(self) -> dict[str, list[torch.nn.Parameter]]:
        """Learnable parameters by group.

        Groups: ``axes``, ``positions``, ``body_transforms``, ``tracker_offsets`` and any group a
        joint-type plugin declares.
        """
        groups: dict[str, list[torch.nn.Parameter]] = {
            AXES: [],
            POSITIONS: [],
            BODY_TRANSFORMS: [],
            TRACKER_OFFSETS: [],
        }
        for frame, transform in zip(self._frames, self.frame_transforms, strict=True):
            key = TRACKER_OFFSETS if frame.kind == TRACKER else BODY_TRANSFORMS
            groups[key].extend(transform.parameters())
        for module in self.joint_modules:
            for group, params in module.groups().items():
                groups.setdefault(group, []).extend(params)
        return groups

    def set_trainable(self, groups: Iterable[str], trainable: bool) -> None:
        """Switch ``requires_grad`` of whole parameter groups.

        Raises:
            UnknownNameError: A group name that does not exist; lists the groups.
        """
        available = self.parameter_groups()
        for group in groups:
            if group not in available:
                raise UnknownNameError("parameter group", group, available, context=self.name)
            for param in available[group]:
                param.requires_grad_(trainable)

    def freeze(self, *groups: str) -> None:
        """Stop learning the given parameter groups (all groups when none are given)."""
        self.set_trainable(groups or self.parameter_groups(), False)

    def unfreeze(self, *groups: str) -> None:
        """Learn the given parameter groups again (all groups when none are given)."""
        self.set_trainable(groups or self.parameter_groups(), True)

    # --- kinematics --------------------------------------------------------------------------

    def forward(
        self,
        q: Tensor,
        root_poses: Mapping[str, Tensor] | None = None,
        frames: Sequence[str] | None = None,
    ) -> dict[str, Tensor]:
        """World poses of the frames for joint coordinates ``q``.

        Args:
            q: ``(m, n_dof)`` (or ``(n_dof,)``) joint coordinates in the order of
                :attr:`joint_names`; cast to the model's dtype and device.
            root_poses: Measured ``(m, 4, 4)`` world poses of floating (free-joint) root bodies;
                a floating body not given stays at its pose in the file.
            frames: Names of the frames to return; all when None.

        Returns:
            Frame name → ``(m, 4, 4)`` world pose (``(4, 4)`` for 1-D ``q``). For MJCF the world is
            MuJoCo's world body; for URDF it is the root link.
        """
        out = self.forward_affine(q, root_poses, frames)
        return {name: kernel.homogeneous(pose) for name, pose in out.items()}

    def forward_rt(
        self,
        q: Tensor,
        root_poses: Mapping[str, Tensor] | None = None,
        frames: Sequence[str] | None = None,
    ) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        """Like :meth:`forward` but returns rotations ``(m, 3, 3)`` and translations ``(m, 3)``."""
        out = self.forward_affine(q, root_poses, frames)
        return ({n: p[..., :3] for n, p in out.items()}, {n: p[..., 3] for n, p in out.items()})

    def forward_affine(
        self,
        q: Tensor,
        root_poses: Mapping[str, Tensor] | None = None,
        frames: Sequence[str] | None = None,
    ) -> dict[str, Tensor]:
        """Like :meth:`forward` but returns affine ``(m, 3, 4)`` poses ``[R | t]``."""
        q = torch.as_tensor(q).to(dtype=self.dtype, device=self.device)
        single = q.ndim == 1
        if single:
            q = q.unsqueeze(0)
        if q.ndim != 2 or q.shape[1] != self.n_dof:
            raise ValueError(
                f"{self.name}: q must have shape (m, {self.n_dof}) for joints {self.joint_names}; "
                f"got {tuple(q.shape)}"
            )
        if root_poses:
            floating = self.floating_bodies()
            for name in root_poses:
                if name not in floating:
                    raise UnknownNameError("floating body", name, floating, context=self.name)
        world = kernel.run(self, q, root_poses, self._needed_frames(frames))
        out: dict[str, Tensor] = {}
        for name in self.frame_names if frames is None else frames:
            pose = world[self._check_frame(name)].expand(q.shape[0], 3, 4)
            out[name] = pose[0] if single else pose
        return out

    def joint_frame_poses(self, q: Tensor | None = None) -> dict[str, Tensor]:
        """World pose of the frame each joint acts in (its axis and point are expressed there).

        That frame is the parent's pose times the body's fixed transform times the motions of the
        joints listed before it on the same body.

        Args:
            q: ``(n_dof,)`` coordinates; :meth:`qpos0`-free zeros when None.

        Returns:
            Joint name → ``(4, 4)`` world pose at ``q`` (floating roots at their file pose).
        """
        return kernel.joint_frame_poses(self, q)

    def _needed_frames(self, frames: Sequence[str] | None) -> list[int]:
        if frames is None:
            return list(range(len(self.frame_names)))
        needed: set[int] = set()
        for name in frames:
            index = self._check_frame(name)
            while index >= 0 and index not in needed:
                needed.add(index)
                index = self._parents[index]
        return sorted(needed)

    # --- export ------------------------------------------------------------------------------

    def to_spec(self) -> ModelSpec:
        """The current (learned) geometry as a :class:`ModelSpec`."""
        return model_spec(self)

    def to_urdf(self, path: str | Path, floating_base: str = "joint") -> None:
        """Write the current geometry as URDF (the ``urdf`` format), read back by yourdfpy.

        ``floating_base="root"`` writes a floating body as the root link (for pinocchio, pk):
        :func:`kinid.model.formats.urdf_writer.write_urdf`.

        Raises:
            ExportError: A joint URDF cannot express (a ball joint), or the check failed.
        """
        from kinid.model.formats.urdf_writer import write_urdf
        from kinid.plugins.manager import model_formats

        if floating_base != "joint":
            return write_urdf(self, Path(path), floating_base)
        model_formats().get("urdf", context="to_urdf")().write(self, Path(path))

    def to_mjcf(self, path: str | Path) -> None:
        """Write the current geometry as MJCF (the ``mjcf`` format), compiled by MuJoCo.

        Raises:
            ExportError: A joint MJCF cannot express, or MuJoCo's check failed.
        """
        from kinid.plugins.manager import model_formats

        model_formats().get("mjcf", context="to_mjcf")().write(self, Path(path))

    def to_pk_chain(self, dtype: torch.dtype | None = None, device=None):
        """The current geometry as a ``pytorch_kinematics.Chain`` (:mod:`kinid.model.pk_interop`).

        Raises:
            ExportError: A joint pytorch-kinematics cannot express (a ball joint).
        """
        from kinid.model.pk_interop import to_pk_chain

        return to_pk_chain(self, dtype=dtype, device=device)

    def extra_repr(self) -> str:
        """Name, frame count and q's columns, shown in the module's repr."""
        return f"name={self.name!r}, frames={len(self.frame_names)}, joints={self.joint_names}"
