"""A model's tree from a spec and back: frames, joint modules and the columns of q they own.

:func:`build_tree` checks the spec (unique names, parents first, mimic leaders, floating joints
only on root bodies) and instantiates one joint-type module per joint; :class:`kinid.KinematicModel`
holds the result. :func:`model_spec` writes a model's current geometry back as a spec.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from kinid.errors import ModelStructureError
from kinid.model.joint_type import JointType
from kinid.model.rigid import RigidTransform
from kinid.model.spec import FrameSpec, JointSpec, MimicSpec, ModelSpec

if TYPE_CHECKING:
    from kinid.model.kinematic_model import KinematicModel

__all__ = ["JointSlot", "Tree", "build_tree", "model_spec"]


@dataclass(frozen=True)
class JointSlot:
    """Where a joint takes its coordinates from."""

    module_index: int
    """Index of the joint's module in :attr:`Tree.joints`."""
    columns: tuple[int, ...]
    """Columns of q it owns (empty for fixed, floating and mimic joints)."""
    mimic: tuple[int, float, float] | None
    """``(leader column, multiplier, offset)`` of a mimic joint, else None."""


@dataclass
class Tree:
    """A model's frames (parents first) and joints, as built from its spec."""

    frame_names: list[str] = field(default_factory=list)
    """Every frame's name, in order."""
    frames: list[FrameSpec] = field(default_factory=list)
    """Every frame's spec."""
    parents: list[int] = field(default_factory=list)
    """Each frame's parent index (-1 at the world)."""
    frame_joints: list[list[JointSlot]] = field(default_factory=list)
    """Each frame's joints, in order."""
    transforms: list[RigidTransform] = field(default_factory=list)
    """Each frame's fixed transform from its parent."""
    joints: list[JointType] = field(default_factory=list)
    """Every joint module, in tree order."""
    dof_names: list[str] = field(default_factory=list)
    """Names of q's columns, in order."""
    joint_index: dict[str, int] = field(default_factory=dict)
    """Joint name → index in :attr:`joints`."""
    joint_columns: dict[str, tuple[int, ...]] = field(default_factory=dict)
    """Joint name → columns of q it owns (mimic joints are absent)."""
    frame_index: dict[str, int] = field(default_factory=dict)
    """Frame name → index."""

    def fixed_to_world(self, index: int) -> bool:
        """True when no moving joint acts between the world and frame ``index``'s parent."""
        parent = self.parents[index]
        while parent >= 0:
            for slot in self.frame_joints[parent]:
                module = self.joints[slot.module_index]
                if module.ndof or module.floating:
                    return False
            parent = self.parents[parent]
        return True

    def floating_frames(self) -> frozenset[int]:
        """Indices of the frames a floating joint drives."""
        return frozenset(
            i
            for i, slots in enumerate(self.frame_joints)
            if any(self.joints[s.module_index].floating for s in slots)
        )


def build_tree(spec: ModelSpec, registry) -> Tree:
    """The frames and joint modules of ``spec``.

    Args:
        spec: The model's spec.
        registry: The joint-type registry.

    Raises:
        ModelStructureError: Duplicate names, a parent that does not exist or comes later, a
            mimic joint whose leader is missing, a floating joint below the root.
        UnknownNameError: A joint type no plugin provides.
    """
    tree = Tree()
    pending: list[tuple[int, int, JointSpec]] = []
    for frame in spec.frames:
        _add_frame(tree, frame, registry, spec.source, spec.name, pending)
    _resolve_mimics(tree, pending, spec.source)
    return tree


def _add_frame(
    tree: Tree, frame: FrameSpec, registry, source: str | None, model: str, pending: list
) -> None:
    where = f"<{frame.kind} name={frame.name!r}>"
    if frame.name in tree.frame_index:
        raise ModelStructureError(f"duplicate body name {frame.name!r}", path=source, element=where)
    if frame.parent is not None and frame.parent not in tree.frame_index:
        raise ModelStructureError(
            f"parent {frame.parent!r} does not exist (or is not above this body)",
            path=source,
            element=where,
        )
    index = len(tree.frame_names)
    tree.frame_index[frame.name] = index
    tree.frame_names.append(frame.name)
    tree.frames.append(frame)
    tree.parents.append(-1 if frame.parent is None else tree.frame_index[frame.parent])
    tree.transforms.append(RigidTransform(frame.pos, frame.quat))
    slots: list[JointSlot] = []
    tree.frame_joints.append(slots)
    for position, joint in enumerate(frame.joints):
        cls = registry.get(joint.type, context=f"{source or model}: <joint name={joint.name!r}>")
        if joint.name in tree.joint_index:
            raise ModelStructureError(
                f"duplicate joint name {joint.name!r}", path=source, element=where
            )
        module: JointType = cls(joint)
        if module.floating and (len(frame.joints) != 1 or not tree.fixed_to_world(index)):
            raise ModelStructureError(
                f"{module.type_name} joint {joint.name!r} must be the only joint of a body "
                "that is fixed to the world (a root body)",
                path=source,
                element=where,
            )
        _check_limits(module, source)
        module_index = len(tree.joints)
        tree.joints.append(module)
        tree.joint_index[joint.name] = module_index
        if joint.mimic is not None:
            pending.append((index, position, joint))
            slots.append(JointSlot(module_index, (), None))
            continue
        names = module.dof_names()
        columns = tuple(range(len(tree.dof_names), len(tree.dof_names) + len(names)))
        tree.dof_names.extend(names)
        tree.joint_columns[joint.name] = columns
        slots.append(JointSlot(module_index, columns, None))


def _check_limits(module: JointType, source: str | None) -> None:
    """Refuse limits no configuration satisfies (``lower > upper``), whatever the file format."""
    for k, limits in enumerate(module.dof_limits() if module.ndof else ()):
        if limits is not None and not limits[0] <= limits[1]:
            dof = f" (DOF {k})" if module.ndof > 1 else ""
            raise ModelStructureError(
                f"joint {module.name!r}{dof} has lower limit {limits[0]:g} above its upper limit "
                f"{limits[1]:g}: no configuration satisfies it; swap them in the file",
                path=source,
                element=f"<joint name={module.name!r}>",
            )


def _resolve_mimics(tree: Tree, pending: list, source: str | None) -> None:
    for frame_index, position, joint in pending:
        mimic = joint.mimic
        leader_columns = tree.joint_columns.get(mimic.leader)
        if leader_columns is None or len(leader_columns) != 1:
            raise ModelStructureError(
                f"mimic joint {joint.name!r} follows {mimic.leader!r}, which is not a one-DOF "
                f"joint of this model; one-DOF joints: "
                + ", ".join(n for n, c in tree.joint_columns.items() if len(c) == 1),
                path=source,
                element=f"<joint name={joint.name!r}>",
            )
        slot = tree.frame_joints[frame_index][position]
        follower = tree.joints[slot.module_index]
        if follower.floating or follower.ndof != 1:
            dof = "floating" if follower.floating else f"{follower.ndof} DOF"
            raise ModelStructureError(
                f"mimic joint {joint.name!r} ({follower.type_name}, {dof}) cannot follow "
                f"{mimic.leader!r}: a mimic joint follows one coordinate of its leader, so it "
                "must be a one-DOF joint; make it a free joint or another type",
                path=source,
                element=f"<joint name={joint.name!r}>",
            )
        tree.frame_joints[frame_index][position] = JointSlot(
            slot.module_index, (), (leader_columns[0], mimic.multiplier, mimic.offset)
        )


def model_spec(model: KinematicModel) -> ModelSpec:
    """The current (learned) geometry of ``model`` as a :class:`ModelSpec`."""
    frames = []
    items = zip(model._frames, model.frame_transforms, model._frame_joints, strict=True)
    for frame, transform, slots in items:
        pos, quat = transform.numpy()
        joints = []
        for slot in slots:
            joint = model.joint_modules[slot.module_index].to_spec()
            if slot.mimic is not None:
                leader_column, gain, offset = slot.mimic
                owner = next(n for n, c in model._joint_columns.items() if leader_column in c)
                joint.mimic = MimicSpec(owner, gain, offset)
            joints.append(joint)
        frames.append(
            FrameSpec(
                name=frame.name,
                parent=frame.parent,
                pos=pos,
                quat=quat,
                joints=joints,
                kind=frame.kind,
                attrs=frame.attrs,
            )
        )
    return ModelSpec(
        name=model.name,
        frames=frames,
        source=model.source,
        world_name=model.world_name,
        attrs=model._spec_attrs,
    )
