"""A marker-anchored chain's root pose, refined frame by frame with the angles.

A chain whose tracked root segment is measured by markers (:mod:`kinid.identify.markers`) is
anchored by the rigid fit of the root's markers' layout: every prediction of a frame is made
relative to that pose. Taken as exact, the fit's noise (its rotation's above all, carried to
the joints below by the segment's length: 6 mm at a knee 0.43 m from femur markers at the hip)
is the same error in every prediction of the frame, and the geometry absorbs it as a bias.

Here the root's pose of each frame is an unknown of the refinement too: the fit ``A_f``
composed with a correction ``C(ξ_f)`` (:func:`root_correction`; ``ξ = (ω, v)``, a rotation
vector and a translation in the fitted frame, about the markers' centroid), and the root's
markers are point residuals ``A_f · C(ξ_f) · l_k - p_fk`` of their layout ``l_k``
(:class:`RootPoseChain`). The six columns of ξ join the frame's q columns: given the geometry
the frames stay independent, so the refinement's arrow system
(:mod:`kinid.identify.refinement.arrow`) holds with ``(n_dof + 6)``-blocks, and the Schur
complement eliminates the root's pose with the angles. The anchor's own pose pair is left out
of the residual (its markers measure it). The layout (the markers' generalised Procrustes fit)
stays fixed: it fixes the root frame's gauge, which learning it too would leave free.

:class:`FrameUnknowns` is the refinement's view of a chain: the module it solves, the batch it
fits and the frames' unknowns; :func:`refine_frames` runs the refinement through it (a chain
without a marker root is refined as it is).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from kinid.geometry import quat_to_matrix
from kinid.identify.batch import Batch
from kinid.identify.markers import MARKER_ANCHOR
from kinid.identify.refinement.refine import RefineOutcome, RefineSettings, refine
from kinid.model import kernel
from kinid.recording.recording import Recording

__all__ = [
    "ROOT_COLUMNS",
    "FrameUnknowns",
    "RootMarkers",
    "RootPoseChain",
    "refine_frames",
    "root_correction",
]

ROOT_COLUMNS = 6
"""Per-frame unknowns of the root's pose correction: a rotation vector, then a translation."""


def root_correction(xi: Tensor) -> Tensor:
    """``(..., 3, 4)`` rigid corrections ``[R(ω) | v]`` of ``(..., 6)`` vectors ``ξ = (ω, v)``.

    ``R(ω)`` is the rotation of the quaternion ``(1, ω/2)`` normalised: smooth everywhere, the
    identity at 0 with derivative ``[ω]×`` there, as the exponential map, and no division by
    ``|ω|``.
    """
    omega, v = xi[..., :3], xi[..., 3:]
    quat = torch.cat([torch.ones_like(omega[..., :1]), 0.5 * omega], dim=-1)
    return kernel.affine(quat_to_matrix(quat), v)


@dataclass(frozen=True)
class RootMarkers:
    """The root segment's markers: their layout and what was measured of them."""

    segment: str
    """The root segment (the chain's anchor)."""
    names: tuple[str, ...]
    """The markers' names in the recording."""
    layout: np.ndarray
    """``(k, 3)`` their coordinates in the root's measured (fitted) frame, metres."""
    track: np.ndarray
    """``(m, k, 3)`` their measured world positions in every recording frame, NaN if missing."""

    @classmethod
    def of(cls, recording: Recording, anchor: str | None) -> RootMarkers | None:
        """The markers of the chain's anchor ``anchor``, or None when it is no marker segment."""
        entry = recording.meta.get(MARKER_ANCHOR)
        if entry is None or anchor is None or entry["segment"] != anchor:
            return None
        layout = np.asarray(entry["layout"], dtype=np.float64)
        return cls(anchor, tuple(entry["markers"]), layout, np.asarray(entry["track"]))


class RootPoseChain(torch.nn.Module):
    """A chain with its anchor's pose corrected per frame; predicts the anchor's markers too.

    It takes ``x = [q | ξ]`` where the chain takes ``q``, and predicts the chain's bodies, then
    the root's markers (point poses: the identity rotation), from the anchor's poses ``A_f``
    corrected by :func:`root_correction`. It has what the refinement's helpers read of a chain
    (``bodies``, ``points``, ``anchor``, ``readings``, ``model``), its markers appended.

    Args:
        chain: The anchored :class:`kinid.identify.chain.TrackedChain`.
        markers: Its anchor's markers.
    """

    def __init__(self, chain, markers: RootMarkers) -> None:
        super().__init__()
        self.chain = chain
        self.bodies = [*chain.bodies, *markers.names]
        self.points = [*chain.points, *markers.names]
        self.anchor = chain.anchor
        self.static_root = None
        self.readings = chain.readings
        model = chain.model
        layout = torch.as_tensor(markers.layout, dtype=model.dtype, device=model.device)
        self.register_buffer("layout", layout, persistent=False)  # (k, 3)

    @property
    def model(self):
        """The chain's model."""
        return self.chain.model

    def forward(self, x: Tensor, anchor_pose: Tensor, *rest: Tensor) -> Tensor:
        """``(b, n_bodies + k, 3, 4)`` predictions from ``x`` ``(b, n_dof + 6)``.

        ``rest``: the chain's other arguments (readings and their rates), passed on.
        """
        n_dof = x.shape[1] - ROOT_COLUMNS
        root = kernel.compose(anchor_pose, root_correction(x[:, n_dof:]))  # (b, 3, 4)
        poses = self.chain(x[:, :n_dof], root, *rest)
        places = root[:, None, :, :3] @ self.layout.unsqueeze(-1)  # (b, k, 3, 1)
        eye = torch.eye(3, dtype=x.dtype, device=x.device).expand(*places.shape[:2], 3, 3)
        markers = torch.cat([eye, places + root[:, None, :, 3:]], dim=-1)
        return torch.cat([poses, markers], dim=1)


class FrameUnknowns:
    """What the refinement solves for a chain: the module, the batch and each frame's unknowns.

    A chain anchored by a marker segment (``markers`` given) is solved as a
    :class:`RootPoseChain`: each frame's unknowns are its angles and its root correction, and
    the batch holds the root's markers; any other chain as it is, its angles alone.

    Args:
        chain: The :class:`kinid.identify.chain.TrackedChain`.
        markers: The anchor's markers, or None.
    """

    def __init__(self, chain, markers: RootMarkers | None = None) -> None:
        self.markers = markers
        self.chain = chain if markers is None else RootPoseChain(chain, markers)
        """The module the refinement solves."""
        self.n_dof = chain.model.n_dof
        self._n_bodies = len(chain.bodies)

    @property
    def root_refined(self) -> bool:
        """Whether the root's pose is refined with the angles."""
        return self.markers is not None

    def batch(self, batch: Batch) -> Batch:
        """The batch the refinement fits: with the root's markers (and not its pose) if refined."""
        if self.markers is None:
            return batch
        world = batch.world
        track = self.markers.track[batch.frames.cpu().numpy()]  # (b, k, 3)
        track = torch.as_tensor(track, dtype=world.dtype, device=world.device)
        seen = torch.isfinite(track).all(dim=-1)  # (b, k)
        eye = torch.eye(3, dtype=world.dtype, device=world.device).expand(*seen.shape, 3, 3)
        points = torch.cat([eye, track.nan_to_num().unsqueeze(-1)], dim=-1)
        points = points * seen[..., None, None]
        mask = batch.mask.clone()
        mask[:, self.chain.anchor] = False  # the markers measure it
        inverse = kernel.invert(batch.anchor).unsqueeze(1)
        relative = kernel.compose(inverse, points) * seen[..., None, None]
        return replace(
            batch,
            world=torch.cat([world, points], dim=1),
            relative=torch.cat([batch.relative, relative], dim=1),
            mask=torch.cat([mask, seen], dim=1),
        )

    def unknowns(self, angles: Tensor, root: Tensor | None = None) -> Tensor:
        """``(m, d)`` the frames' unknowns: ``angles``, and ``root`` (zeros: none) if refined."""
        if self.markers is None:
            return angles
        if root is None:
            root = angles.new_zeros(angles.shape[0], ROOT_COLUMNS)
        return torch.cat([angles, root.to(angles)], dim=1)

    def split(self, unknowns: Tensor) -> tuple[Tensor, Tensor | None]:
        """``(angles (m, n_dof), root (m, 6) or None)`` of the frames' unknowns."""
        if self.markers is None:
            return unknowns, None
        return unknowns[:, : self.n_dof], unknowns[:, self.n_dof :]

    def anchor_poses(self, batch: Batch, root: Tensor) -> Tensor:
        """``(m, 3, 4)`` the anchor's refined poses in ``batch``'s frames."""
        return kernel.compose(batch.anchor, root_correction(root.to(batch.anchor)))

    def finish(self, solved: Tensor, outcome: RefineOutcome) -> Tensor:
        """The angles of the refinement's solution ``solved``; its root part goes to ``outcome``.

        Sets ``outcome.root`` (the refined root corrections, or None) and keeps the chain's
        own bodies' robust weights in ``outcome.weights``.
        """
        angles, outcome.root = self.split(solved)
        if self.markers is not None and outcome.weights is not None:
            outcome.weights = outcome.weights[:, : self._n_bodies]
        return angles


def refine_frames(
    unknowns: FrameUnknowns,
    params: list[torch.nn.Parameter],
    batch: Batch,
    angles: Tensor,
    settings: RefineSettings | None = None,
    root: Tensor | None = None,
) -> tuple[Tensor, RefineOutcome]:
    """:func:`kinid.identify.refinement.refine.refine` of ``unknowns``' chain.

    Args:
        unknowns: The refinement's view of the chain.
        params: The geometry parameters to refine (in place).
        batch: The frames (the dataset's batch; the root's markers are added here).
        angles: ``(m, n_dof)`` starting coordinates.
        settings: Refinement settings.
        root: ``(m, 6)`` starting root corrections (zeros when None; refined roots only).

    Returns:
        The refined ``(m, n_dof)`` coordinates and the outcome: its ``root`` the refined
        corrections (None when the root is not refined), its ``weights`` the chain's bodies'.
    """
    if not unknowns.root_refined:
        return refine(unknowns.chain, params, batch, angles, settings)
    start = unknowns.unknowns(angles, root)
    solved, outcome = refine(unknowns.chain, params, unknowns.batch(batch), start, settings)
    return unknowns.finish(solved, outcome), outcome
