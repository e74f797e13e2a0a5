"""A model's tree from its spec, checked, without torch: frames, joints and the columns of q.

:func:`outline` checks a spec the way :class:`kinid.KinematicModel` needs it (unique names,
parents first, one-DOF limits a configuration satisfies, floating joints only on root bodies,
mimic joints that follow a one-DOF joint) and lays out q's columns, from what the joint types'
classes declare (``ndof``, ``dof_suffixes``, ``floating``: :meth:`Registry.info
<kinid.plugins.registry.Registry.info>`), so a type registered lazily is not imported.
``kinid show`` prints a model from it; :func:`kinid.model.building.build_tree` builds the joint
modules on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from kinid.errors import ModelStructureError
from kinid.model.spec import FrameSpec, JointSpec, ModelSpec

__all__ = ["JointSlot", "Outline", "outline", "check_limits", "mimic_leader"]


@dataclass(frozen=True)
class JointSlot:
    """Where a joint takes its coordinates from."""

    module_index: int
    """Index of the joint in :attr:`Outline.joint_specs` (and of its module in a tree)."""
    columns: tuple[int, ...]
    """Columns of q it owns (empty for fixed, floating and mimic joints)."""
    mimic: tuple[int, float, float] | None
    """``(leader column, multiplier, offset)`` of a mimic joint, else None."""


@dataclass
class Outline:
    """A model's frames (parents first) and joints, as laid out from its spec."""

    frame_names: list[str] = field(default_factory=list)
    """Every frame's name, in order."""
    frames: list[FrameSpec] = field(default_factory=list)
    """Every frame's spec."""
    parents: list[int] = field(default_factory=list)
    """Each frame's parent index (-1 at the world)."""
    frame_joints: list[list[JointSlot]] = field(default_factory=list)
    """Each frame's joints, in order."""
    joint_specs: list[JointSpec] = field(default_factory=list)
    """Every joint's spec, in tree order."""
    joint_types: list[Any] = field(default_factory=list)
    """Every joint's registered class (or its :class:`~kinid.plugins.registry.PendingClass`)."""
    dof_names: list[str] = field(default_factory=list)
    """Names of q's columns, in order."""
    joint_index: dict[str, int] = field(default_factory=dict)
    """Joint name → index in :attr:`joint_specs`."""
    joint_columns: dict[str, tuple[int, ...]] = field(default_factory=dict)
    """Joint name → columns of q it owns (mimic joints are absent)."""
    frame_index: dict[str, int] = field(default_factory=dict)
    """Frame name → index."""

    def fixed_to_world(self, index: int) -> bool:
        """True when no moving joint acts between the world and frame ``index``'s parent."""
        parent = self.parents[index]
        while parent >= 0:
            for slot in self.frame_joints[parent]:
                cls = self.joint_types[slot.module_index]
                if cls.ndof or cls.floating:
                    return False
            parent = self.parents[parent]
        return True

    def floating_frames(self) -> frozenset[int]:
        """Indices of the frames a floating joint drives."""
        return frozenset(
            i
            for i, slots in enumerate(self.frame_joints)
            if any(self.joint_types[s.module_index].floating for s in slots)
        )

    def mimic_of(self, name: str) -> tuple[str, float, float] | None:
        """``(leader, multiplier, offset)`` when joint ``name`` mimics another joint, else None."""
        return mimic_leader(self.joint_index[name], self.frame_joints, self.joint_columns)


def mimic_leader(index: int, frame_joints, joint_columns) -> tuple[str, float, float] | None:
    """``(leader joint, multiplier, offset)`` when the joint module ``index`` is a mimic.

    Args:
        index: The joint module's index.
        frame_joints: Per frame, its :class:`JointSlot` s.
        joint_columns: Joint name → the q columns it owns.
    """
    for slots in frame_joints:
        for slot in slots:
            if slot.module_index == index and slot.mimic is not None:
                leader, gain, offset = slot.mimic
                owner = next(n for n, c in joint_columns.items() if leader in c)
                return owner, gain, offset
    return None


def outline(spec: ModelSpec, registry) -> Outline:
    """The checked layout of ``spec``'s tree.

    Args:
        spec: The model's spec.
        registry: The joint-type registry.

    Raises:
        ModelStructureError: Duplicate names, a parent that does not exist or comes later, a
            one-DOF joint whose lower limit is above its upper one, a mimic joint whose leader
            is missing, a floating joint below the root.
        UnknownNameError: A joint type no plugin provides.
    """
    tree = Outline()
    pending: list[tuple[int, int, JointSpec]] = []
    for frame in spec.frames:
        _add_frame(tree, frame, registry, spec.source, spec.name, pending)
    _resolve_mimics(tree, pending, spec.source)
    return tree


def _add_frame(
    tree: Outline, frame: FrameSpec, registry, source: str | None, model: str, pending: list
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
    slots: list[JointSlot] = []
    tree.frame_joints.append(slots)
    for position, joint in enumerate(frame.joints):
        cls = registry.info(joint.type, context=f"{source or model}: <joint name={joint.name!r}>")
        if joint.name in tree.joint_index:
            raise ModelStructureError(
                f"duplicate joint name {joint.name!r}", path=source, element=where
            )
        if cls.floating and (len(frame.joints) != 1 or not tree.fixed_to_world(index)):
            raise ModelStructureError(
                f"{cls.type_name} joint {joint.name!r} must be the only joint of a body "
                "that is fixed to the world (a root body)",
                path=source,
                element=where,
            )
        if cls.ndof == 1 and not cls.floating and joint.range is not None:
            check_limits(joint.name, 1, [(float(joint.range[0]), float(joint.range[1]))], source)
        module_index = len(tree.joint_specs)
        tree.joint_specs.append(joint)
        tree.joint_types.append(cls)
        tree.joint_index[joint.name] = module_index
        if joint.mimic is not None:
            pending.append((index, position, joint))
            slots.append(JointSlot(module_index, (), None))
            continue
        names = [] if cls.floating else [joint.name + suffix for suffix in cls.dof_suffixes]
        columns = tuple(range(len(tree.dof_names), len(tree.dof_names) + len(names)))
        tree.dof_names.extend(names)
        tree.joint_columns[joint.name] = columns
        slots.append(JointSlot(module_index, columns, None))


def check_limits(
    name: str, ndof: int, limits: list[tuple[float, float] | None], source: str | None
) -> None:
    """Refuse limits no configuration satisfies (``lower > upper``), whatever the file format.

    Args:
        name: The joint's name.
        ndof: Its number of DOF.
        limits: Per DOF, ``(lower, upper)`` or None.
        source: The model's file, for the message.

    Raises:
        ModelStructureError: A DOF's lower limit is above its upper one.
    """
    for k, pair in enumerate(limits):
        if pair is not None and not pair[0] <= pair[1]:
            dof = f" (DOF {k})" if ndof > 1 else ""
            raise ModelStructureError(
                f"joint {name!r}{dof} has lower limit {pair[0]:g} above its upper limit "
                f"{pair[1]:g}: no configuration satisfies it; swap them in the file",
                path=source,
                element=f"<joint name={name!r}>",
            )


def _resolve_mimics(tree: Outline, pending: list, source: str | None) -> None:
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
        follower = tree.joint_types[slot.module_index]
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
