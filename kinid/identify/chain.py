"""The decoder of an identification run: joint angles → predicted measured poses.

:class:`TrackedChain` binds a :class:`kinid.KinematicModel` to the bodies a recording tracks. Each
tracked body gets a tracker frame (:meth:`KinematicModel.add_tracker`) whose learnable offset maps
the body's model frame to the frame the motion-capture cluster reports. The chain is placed in the
data's world in one of two ways:

- **anchored** (the usual case): a tracked body with no moving joint between it and the model's
  world — the root segment — anchors the chain. Every prediction is made relative to its measured
  pose, so the model's world placement drops out. The anchor's tracker offset is fixed at the
  identity (it is a gauge of the whole chain), and its own pose is reproduced exactly.
- **registered**: when no such body is tracked, the model's world is the data's world up to a
  learnable rigid registration.

Two kinds of measurement besides full poses (robot calibration):

- a **point-tracked** body (a laser tracker's reflector) is measured by position only. Its
  tracker's offset is the reflector's unknown, learnable position on the body; its rotation is
  fixed (the data cannot see it), and the chain predicts the identity rotation for it, which the
  dataset also puts in its measured pose, so the rotation part of its residual is zero. It
  cannot anchor the chain.
- **joint readings** (:mod:`kinid.identify.readings`): measured coordinates are the reading
  plus a learnable offset, not the encoder's output.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor

from kinid.errors import ConfigError, UnknownNameError
from kinid.identify.readings import JOINT_OFFSETS, JOINT_SCALES, TIME_OFFSETS, JointReadings
from kinid.model import kernel
from kinid.model.kinematic_model import TRACKER, KinematicModel
from kinid.model.rigid import RigidTransform
from kinid.model.trackers import adopt_written_tracker
from kinid.model.tree import tracked_below

__all__ = ["TrackedChain", "REGISTRATION", "find_anchor", "read_coordinates"]

REGISTRATION = "registration"
"""Parameter group of the world registration of a chain without an anchor."""


def find_anchor(
    model: KinematicModel, bodies: Sequence[str], points: Sequence[str] = ()
) -> int | None:
    """The index of the tracked body closest to the world with no moving joint above it.

    Point-tracked bodies do not count (a position cannot place a chain); None when there is no
    such body.
    """
    best, best_depth = None, None
    for index, name in enumerate(bodies):
        if name in points:
            continue
        depth, moving, frame = 0, False, name
        while frame is not None:
            for joint in model.frame_joint_names(frame):
                module = model.joint(joint)
                own_free = frame == name and module.floating
                moving |= bool(module.ndof or module.floating) and not own_free
            frame = model.parent(frame)
            depth += 1
        if not moving and (best_depth is None or depth < best_depth):
            best, best_depth = index, depth
    return best


def read_coordinates(
    model: KinematicModel, names: Sequence[str]
) -> tuple[list[str], dict[str, str]]:
    """The readings that are coordinates of the model, and the others with why they are not.

    A robot's ``JointState`` carries every joint it drives: mimic followers, grippers, wheels,
    a second arm. Only a coordinate of the model (:attr:`KinematicModel.joint_names`) is a
    reading to calibrate; each other name is left out with its reason: ``not in the model``,
    ``a mimic follower of <leader>``, ``a fixed joint`` (``a free joint``...: a joint without
    coordinates) or ``a joint of coordinates <names>`` (a multi-DOF joint read by its name).
    """
    coordinates, joints = set(model.joint_names), model.joints()
    read: list[str] = []
    left_out: dict[str, str] = {}
    for name in names:
        if name in coordinates:
            read.append(name)
        elif name not in joints:
            left_out[name] = "not in the model"
        elif (mimic := model.mimic_of(name)) is not None:
            left_out[name] = f"a mimic follower of {mimic[0]}"
        elif not model.joint_columns(name):
            left_out[name] = f"a {joints[name].type_name} joint"
        else:
            listed = ", ".join(model.joint_names[c] for c in model.joint_columns(name))
            left_out[name] = f"a joint of coordinates {listed}"
    return read, left_out


class TrackedChain(torch.nn.Module):
    """A model with trackers on the recorded bodies; predicts their measured poses from q.

    Args:
        model: The model to identify; trackers are added to it.
        bodies: Names of the tracked bodies (model body/link names), in the data's order.
        points: The bodies of ``bodies`` measured by position only.
        readings: Names of the joints the data give readings of; those that are not
            coordinates (:attr:`kinid.KinematicModel.joint_names`) are left out
            (:attr:`readings_left_out`, :func:`read_coordinates`).
        learn_scale: Learn a scale of each reading, not only its offset.
        static_root: The tracked root segment does not move (a robot's base): instead of
            anchoring the chain, whose predictions would then carry the root's measurement
            noise to every body, it is one more measured body of a registered chain (with the
            readings, the registration and the root's tracker offset are both determined).
        time_streams: Read coordinate → the stream its readings came in, to estimate each
            stream's time offset to the frames (:data:`kinid.identify.readings.TIME_OFFSETS`);
            None: no time offsets.

    Raises:
        UnknownNameError: A body the model does not have (lists the model's bodies).
        ConfigError: A floating (free-joint) body that is not the anchor, or no body given.
    """

    def __init__(
        self,
        model: KinematicModel,
        bodies: Sequence[str],
        *,
        points: Sequence[str] = (),
        readings: Sequence[str] = (),
        learn_scale: bool = False,
        static_root: bool = False,
        time_streams: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__()
        if not bodies:
            raise ConfigError("no tracked bodies to identify the model from")
        model_bodies = [n for n in model.frame_names if model.frame_kind(n) != TRACKER]
        for name in bodies:
            marker = name in points and name in model.frame_names  # a marker's tracker frame
            if name not in model_bodies and not marker:
                raise UnknownNameError(
                    "body",
                    name,
                    model_bodies,
                    context=f"data body not in model {model.source or model.name}",
                )
        readings, left_out = read_coordinates(model, readings)
        self.readings_left_out = left_out
        """Joint readings that are not coordinates of the model → why; left out of the fit."""
        self.model = model
        self.bodies = list(bodies)
        self.points = [name for name in self.bodies if name in set(points)]
        """The bodies measured by position only."""
        self.anchor = find_anchor(model, self.bodies, self.points)
        """Index into :attr:`bodies` of the anchoring body, or None (registered)."""
        self.static_root: str | None = None
        """The tracked root segment measured as a body of a registered chain, or None."""
        if static_root and readings and self.anchor is not None:
            self.static_root, self.anchor = self.bodies[self.anchor], None
        for body in model.floating_bodies():
            if self.anchor is None or body != self.bodies[self.anchor]:
                raise ConfigError(
                    f"floating body {body!r} of {model.source or model.name} is not the tracked "
                    "root segment; kinid cannot place it (track it, or weld it to the world)"
                )
        self.trackers = [
            name
            if model.frame_kind(name) == TRACKER
            else adopt_written_tracker(model, name) or model.add_tracker(name)
            for name in self.bodies
        ]
        if self.anchor is not None:
            anchor = model.frame_transforms[model.frame_names.index(self.trackers[self.anchor])]
            for param in anchor.parameters():  # a gauge, unless the joints are read
                param.requires_grad_(bool(readings))
            self.registration = None
        else:
            dtype = model.dtype
            self.registration = RigidTransform([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]).to(dtype)
        keep = torch.ones(len(self.bodies), 3, 4, dtype=model.dtype)
        for name in self.points:
            index = self.bodies.index(name)
            keep[index, :, :3] = 0.0
            tracker = model.frame_names.index(self.trackers[index])
            model.frame_transforms[tracker].quat_raw.requires_grad_(False)
        self.register_buffer("_keep", keep, persistent=False)
        self.register_buffer("_point_rotation", (1.0 - keep) * torch.eye(3, 4, dtype=keep.dtype))
        self.readings: JointReadings | None = None
        """The measured coordinates' offsets (and scales), or None without readings."""
        if readings:
            names = list(model.joint_names)
            columns = sorted(names.index(name) for name in readings)
            read = [names[c] for c in columns]
            streams = None if time_streams is None else [time_streams[n] for n in read]
            self.readings = JointReadings(
                columns, read, model.n_dof, learn_scale, model.dtype, streams=streams
            )

    def tracked_parents(self) -> list[int]:
        """For each tracked body, the index of the nearest tracked body above it (or -1)."""
        index = {name: i for i, name in enumerate(self.bodies)}
        out = []
        for name in self.bodies:
            parent = self.model.parent(name)
            while parent is not None and parent not in index:
                parent = self.model.parent(parent)
            out.append(-1 if parent is None else index[parent])
        return out

    def dof_bodies(self) -> list[int]:
        """For each column of q, the tracked body whose pose (in its tracked parent) it moves.

        That is the only tracked body the joint's subtree reaches first; ``-1`` when the subtree
        reaches several or none, or the joint mimics another.
        """
        index = {name: i for i, name in enumerate(self.bodies)}
        out = [-1] * self.model.n_dof
        for frame in self.model.frame_names:
            for joint in self.model.frame_joint_names(frame):
                below = tracked_below(self.model, frame, index)
                for column in self.model.joint_columns(joint):
                    out[column] = index[below[0]] if len(below) == 1 else -1
        return out

    def measured_frames(self) -> dict[str, str]:
        """Body → its tracker frame, for the pose-tracked bodies: the frames the data measure.

        A point-tracked body's tracker has no measured orientation, so it is not a frame to
        express joints in.
        """
        return {
            body: tracker
            for body, tracker in zip(self.bodies, self.trackers, strict=True)
            if body not in self.points
        }

    @property
    def anchor_name(self) -> str | None:
        """Name of the anchoring body, or None."""
        return None if self.anchor is None else self.bodies[self.anchor]

    def geometry_parameters(self, groups: Sequence[str]) -> list[torch.nn.Parameter]:
        """Trainable parameters of the given model groups plus the registration, if any.

        Raises:
            UnknownNameError: An unknown group (lists the groups).
        """
        available = self.model.parameter_groups()
        own = {REGISTRATION: [] if self.registration is None else [*self.registration.parameters()]}
        own[JOINT_OFFSETS] = [] if self.readings is None else [self.readings.offset]
        own[JOINT_SCALES] = [] if self.readings is None else [self.readings.scale]
        timed = self.readings is not None and self.readings.streams
        own[TIME_OFFSETS] = [self.readings.time_offset] if timed else []
        params: list[torch.nn.Parameter] = []
        for group in groups:
            if group in own:
                params.extend(p for p in own[group] if p.requires_grad)
                continue
            if group not in available:
                raise UnknownNameError(
                    "parameter group", group, [*available, *own], context="--learn"
                )
            params.extend(p for p in available[group] if p.requires_grad)
        seen: set[int] = set()
        return [p for p in params if not (id(p) in seen or seen.add(id(p)))]

    def joint_values(
        self, q: Tensor, readings: Tensor | None, rates: Tensor | None = None
    ) -> Tensor:
        """The model's coordinates: ``q`` with the joint readings (and their offsets) applied.

        ``rates`` (the readings' rates of change) apply the readings' time offsets
        (:class:`kinid.identify.readings.JointReadings`); without them the readings are taken as
        sampled.

        Raises:
            ValueError: The chain has readings and ``readings`` is None.
        """
        if self.readings is None:
            return q
        if readings is None:
            raise ValueError("a chain with joint readings needs the batch's readings")
        return self.readings(q, readings.to(q.dtype), None if rates is None else rates.to(q.dtype))

    def forward(
        self,
        q: Tensor,
        anchor_pose: Tensor | None = None,
        readings: Tensor | None = None,
        reading_rates: Tensor | None = None,
    ) -> Tensor:
        """Predicted measured poses of every tracked body.

        Args:
            q: ``(b, n_dof)`` joint coordinates (the measured columns are replaced by their
                readings where there are readings).
            anchor_pose: ``(b, 3, 4)`` measured pose of the anchor (anchored chains only).
            readings: ``(b, n_dof)`` raw joint readings, NaN where not measured (chains with
                readings only).
            reading_rates: ``(b, n_dof)`` their rates of change, to apply the time offsets.

        Returns:
            ``(b, n_bodies, 3, 4)`` affine poses ``[R | t]`` in the data's world frame (the
            identity rotation for point-tracked bodies).
        """
        q = self.joint_values(q, readings, reading_rates)
        # a floating anchor stays at its file pose: the relative prediction cancels it
        world = self.model.forward_affine(q, frames=self.trackers)
        poses = torch.stack([world[name] for name in self.trackers], dim=1)  # (b, n, 3, 4)
        if self.anchor is not None:
            if anchor_pose is None:
                raise ValueError("an anchored chain needs the anchor's measured pose")
            relative = kernel.invert(poses[:, self.anchor])  # (b, 3, 4)
            base = kernel.compose(anchor_pose, relative)  # data world ← model world
            out = kernel.compose(base.unsqueeze(1), poses)
        else:
            rot, trans = self.registration()
            out = kernel.compose(kernel.affine(rot, trans), poses)
        if self.points:
            out = out * self._keep + self._point_rotation
        return out

    def world_from_model(self) -> Tensor | None:
        """The registration ``(3, 4)`` (data world ← model world), or None when anchored."""
        if self.registration is None:
            return None
        return kernel.affine(*self.registration())
