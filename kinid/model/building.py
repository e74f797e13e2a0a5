"""A model's tree from a spec and back: frames, joint modules and the columns of q they own.

:func:`build_tree` checks and lays out the spec (:func:`kinid.model.outline.outline`: unique
names, parents first, mimic leaders, floating joints only on root bodies) and instantiates one
joint-type module per joint; :class:`kinid.KinematicModel` holds the result. :func:`model_spec`
writes a model's current geometry back as a spec.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

from kinid.model.joint_type import JointType
from kinid.model.outline import JointSlot, Outline, check_limits, outline
from kinid.model.rigid import RigidTransform
from kinid.model.spec import FrameSpec, MimicSpec, ModelSpec

if TYPE_CHECKING:
    from kinid.model.kinematic_model import KinematicModel

__all__ = ["JointSlot", "Tree", "build_tree", "model_spec"]


@dataclass
class Tree(Outline):
    """A model's frames and joints as built from its spec: the outline with the modules."""

    transforms: list[RigidTransform] = field(default_factory=list)
    """Each frame's fixed transform from its parent."""
    joints: list[JointType] = field(default_factory=list)
    """Every joint module, in tree order."""


def build_tree(spec: ModelSpec, registry) -> Tree:
    """The frames and joint modules of ``spec``.

    Args:
        spec: The model's spec.
        registry: The joint-type registry.

    Raises:
        ModelStructureError: Duplicate names, a parent that does not exist or comes later,
            limits no configuration satisfies, a mimic joint whose leader is missing, a floating
            joint below the root (:func:`kinid.model.outline.outline`).
        UnknownNameError: A joint type no plugin provides.
    """
    laid_out = outline(spec, registry)
    tree = Tree(**{f.name: getattr(laid_out, f.name) for f in fields(Outline)})
    tree.transforms = [RigidTransform(frame.pos, frame.quat) for frame in tree.frames]
    for joint in tree.joint_specs:
        cls = registry.get(
            joint.type, context=f"{spec.source or spec.name}: <joint name={joint.name!r}>"
        )
        module: JointType = cls(joint)
        if module.ndof:
            check_limits(module.name, module.ndof, module.dof_limits(), spec.source)
        tree.joints.append(module)
    tree.joint_types = [type(module) for module in tree.joints]
    # q's columns as the modules name them (the outline names them by dof_suffixes)
    tree.dof_names = [
        name
        for joint_name in tree.joint_columns
        for name in tree.joints[tree.joint_index[joint_name]].dof_names()
    ]
    return tree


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
