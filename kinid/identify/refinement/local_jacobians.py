"""A tracked chain as a tree of local transforms, each with the Jacobian of its own value.

A :class:`kinid.identify.chain.TrackedChain` predicts a tracker's pose as a product of local
transforms along the tree: the registration (registered chains), then per frame its fixed
transform (a :class:`kinid.model.rigid.RigidTransform`: body, link, site or tracker offset)
followed by the motions of its joints. Every geometry parameter and every column of q enters
only one of them (a mimicked joint's column also enters its mimic joints). :func:`chain_factors`
lists them (a :class:`Factor` each, with the parameters and columns it reads);
:func:`rigid_jacobians` (all fixed transforms at once, the quaternion's derivative in closed
form, :func:`quat_matrix_derivative`) and :func:`joint_jacobian` (forward-mode AD on one joint
alone) evaluate them with the derivatives of their ``(3, 4)`` values by those. A joint is only
ever called through :meth:`~kinid.JointType.linear_terms` / :meth:`~kinid.JointType.transform`,
as the kernel calls it, so a third-party type needs nothing more.
:mod:`kinid.identify.refinement.geometry_jacobian` propagates the derivatives along the tree.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from kinid.geometry import quat_to_matrix
from kinid.identify.chain import TrackedChain
from kinid.identify.refinement.forward_ad import FORWARD_AD
from kinid.model import kernel
from kinid.model.joint_derivatives import LinearTermsDerivatives
from kinid.model.kinematic_model import KinematicModel
from kinid.model.rigid import RigidTransform

__all__ = [
    "Factor",
    "ChainFactors",
    "UnsupportedChain",
    "chain_factors",
    "quat_matrix_derivative",
    "rigid_jacobians",
    "joint_jacobian",
]


class UnsupportedChain(Exception):
    """The chain has a structure :func:`chain_factors` cannot list (callers fall back to AD)."""


class _Motion(torch.nn.Module):
    """A joint as a module: ``forward(qj)`` gives its motion's pieces, as the kernel runs it.

    The kernel uses :meth:`~kinid.JointType.linear_terms` where a joint gives them, else
    :meth:`~kinid.JointType.transform`; a joint without DOF is a constant ``transform``.
    """

    def __init__(self, joint: torch.nn.Module, constant: bool) -> None:
        super().__init__()
        self.inner = joint
        self.constant = constant

    def forward(self, qj: Tensor, closed_form: bool = False):
        """``(coeffs (m, k), basis (k, 3, 4), base (3, 4))``, or ``(motion (m, 3, 4),)``.

        With ``closed_form``, the joint's :meth:`~kinid.JointType.linear_terms_derivatives`
        (None where it has none).
        """
        if closed_form:
            return None if self.constant else self.inner.linear_terms_derivatives(qj)
        terms = None if self.constant else self.inner.linear_terms(qj)
        if terms is None:
            return (kernel.affine(*self.inner.transform(qj)),)
        return tuple(terms)


def _motion(pieces: tuple[Tensor, ...]) -> Tensor:
    """``(m, 3, 4)`` motion from :class:`_Motion`'s pieces: ``base + coeffs · basis``."""
    if len(pieces) == 1:
        return pieces[0]
    coeffs, basis, base = pieces
    return torch.addmm(base.reshape(12), coeffs, basis.reshape(-1, 12)).view(-1, 3, 4)


def _motion_tangents(pieces: tuple[Tensor, ...], tangents: tuple[Tensor, ...]) -> Tensor:
    """``(n, m, 3, 4)`` derivatives of :func:`_motion` from those of its pieces (``n`` each).

    For linear terms, the product rule: ``d base + d coeffs · basis + coeffs · d basis``.
    """
    if len(pieces) == 1:
        return tangents[0]
    coeffs, basis, _ = pieces
    d_coeffs, d_basis, d_base = tangents  # (n, m, k), (n, k, 3, 4), (n, 3, 4)
    n, k = d_basis.shape[:2]
    out = d_coeffs @ basis.reshape(k, 12) + coeffs @ d_basis.reshape(n, k, 12)
    return (out + d_base.reshape(n, 1, 12)).view(n, -1, 3, 4)


@dataclass(frozen=True, eq=False)
class Factor:
    """One local transform of the chain's product."""

    parent: int
    """Index of the factor it follows in the product (-1: the first of a path)."""
    module: torch.nn.Module
    """The frame transform (:class:`~kinid.model.rigid.RigidTransform`) or the joint."""
    motion: _Motion | None
    """The joint's motion as a module; None for a frame transform."""
    theta: tuple[tuple[str, torch.Size, int], ...]
    """``(name in the module, shape, first θ column)`` of each of its parameters in θ."""
    theta_columns: tuple[int, ...]
    """Columns of θ it reads: those parameters flattened, in :attr:`theta`'s order."""
    q_columns: tuple[int, ...]
    """Columns of q it reads: a joint's own, a mimic joint's leader, none for a fixed one."""
    mimic: tuple[float, float] | None
    """``(multiplier, offset)`` of a mimic joint (its coordinate is ``m·q[leader] + o``)."""
    bodies: frozenset[int]
    """Tracked bodies (indices into ``chain.bodies``) whose tracker pose it enters."""

    @property
    def n_columns(self) -> int:
        """How many derivatives it has (θ columns, then q columns)."""
        return len(self.theta_columns) + len(self.q_columns)

    def values(self, theta: Tensor) -> dict[str, Tensor]:
        """Its parameters' values in ``theta`` by name (those not in θ are left out)."""
        return {
            name: theta[start : start + shape.numel()].view(shape)
            for name, shape, start in self.theta
        }


@dataclass(frozen=True, eq=False)
class ChainFactors:
    """The local transforms of a chain, parents first."""

    factors: list[Factor]
    """Every local transform the tracked poses need, each after its parent."""
    ends: list[int]
    """Per tracked body, the factor whose product is its tracker's model-world pose."""
    anchor: int | None
    """Index of the anchoring body, or None (registered)."""


def _theta_slots(module: torch.nn.Module, columns: dict[int, int]):
    return tuple(
        (name, param.shape, columns[id(param)])
        for name, param in module.named_parameters()
        if id(param) in columns
    )


def chain_factors(chain, params: Sequence[torch.nn.Parameter]) -> ChainFactors:
    """The local transforms of ``chain`` and the columns of θ (``params`` flattened) they read.

    Raises:
        UnsupportedChain: ``chain`` is not a plain :class:`~kinid.identify.chain.TrackedChain`
            over a plain :class:`kinid.KinematicModel` (one with joint readings or point-tracked
            bodies is not: forward-mode AD handles those), a frame transform is not a
            :class:`~kinid.model.rigid.RigidTransform`, or a parameter of ``params`` belongs to
            none of the chain's transforms and joints.
    """
    if not isinstance(chain, TrackedChain) or type(chain).forward is not TrackedChain.forward:
        raise UnsupportedChain("not a plain TrackedChain")
    model = chain.model
    if not isinstance(model, KinematicModel):
        raise UnsupportedChain("not a KinematicModel")
    if type(model).forward_affine is not KinematicModel.forward_affine:
        raise UnsupportedChain("the model's kinematics are overridden")
    if chain.readings is not None or chain.points:
        raise UnsupportedChain("joint readings or point-tracked bodies")
    columns: dict[int, int] = {}
    offset = 0
    for param in params:
        columns.setdefault(id(param), offset)
        offset += param.numel()
    known = {id(p) for p in model.parameters()}
    if chain.registration is not None:
        known |= {id(p) for p in chain.registration.parameters()}
    if any(id(p) not in known for p in params) or len(columns) != len(params):
        raise UnsupportedChain("a parameter outside the model's transforms, or repeated")
    rigid = [*model.frame_transforms, *([chain.registration] if chain.registration else [])]
    if not all(isinstance(t, RigidTransform) for t in rigid):
        raise UnsupportedChain("a frame transform that is not a RigidTransform")
    index = {name: i for i, name in enumerate(model.frame_names)}
    needed: set[int] = set()
    for tracker in chain.trackers:
        frame: str | None = tracker
        while frame is not None and index[frame] not in needed:
            needed.add(index[frame])
            frame = model.parent(frame)
    factors: list[Factor] = []
    ends = [-1] * len(model.frame_names)

    def add(module, joint, parent, q_columns=(), mimic=None) -> int:
        slots = _theta_slots(module, columns)
        flat = tuple(c for _, shape, start in slots for c in range(start, start + shape.numel()))
        motion = _Motion(module, not q_columns) if joint else None
        factors.append(Factor(parent, module, motion, slots, flat, tuple(q_columns), mimic, {}))
        return len(factors) - 1

    root = -1
    if chain.registration is not None:
        root = add(chain.registration, False, -1)
    for i in sorted(needed):
        transform = model.frame_transforms[i]
        parent = model.parent(model.frame_names[i])
        last = add(transform, False, root if parent is None else ends[index[parent]])
        for name in model.frame_joint_names(model.frame_names[i]):
            module = model.joint(name)
            if module.floating:
                continue  # the kernel leaves an unmeasured floating root at its file pose
            mimic = model.mimic_of(name)
            if mimic is not None:
                leader, gain, shift = mimic
                last = add(module, True, last, model.joint_columns(leader)[:1], (gain, shift))
            else:
                last = add(module, True, last, model.joint_columns(name))
        ends[i] = last
    below: list[set[int]] = [set() for _ in factors]
    tracked = [ends[index[t]] for t in chain.trackers]
    for body, end in enumerate(tracked):
        f = end
        while f >= 0:
            below[f].add(body)
            f = factors[f].parent
    factors = [
        dataclasses.replace(f, bodies=frozenset(b)) for f, b in zip(factors, below, strict=True)
    ]
    return ChainFactors(factors, tracked, chain.anchor)


def quat_matrix_derivative(quat: Tensor) -> Tensor:
    """``(..., 4, 3, 3)``: derivatives of :func:`kinid.geometry.quat_to_matrix` by the raw ``quat``.

    The rotation of the unit ``u = quat / |quat|`` is quadratic in ``u``; ``du/dquat`` is
    ``(I - u uᵀ) / |quat|``.
    """
    norm = torch.linalg.vector_norm(quat, dim=-1, keepdim=True)
    u = quat / norm
    w, x, y, z = (2.0 * u).unbind(-1)
    o = torch.zeros_like(w)

    def matrix(*rows):
        return torch.stack([torch.stack(row, -1) for row in rows], -2)

    by_u = torch.stack(
        [
            matrix((o, -z, y), (z, o, -x), (-y, x, o)),
            matrix((o, y, z), (y, -2 * x, -w), (z, w, -2 * x)),
            matrix((-2 * y, x, w), (x, o, z), (-w, z, -2 * y)),
            matrix((-2 * z, -w, x), (w, -2 * z, y), (x, y, o)),
        ],
        dim=-3,
    )  # (..., 4, 3, 3): by w, x, y, z of u
    eye = torch.eye(4, dtype=quat.dtype, device=quat.device)
    project = (eye - u.unsqueeze(-1) * u.unsqueeze(-2)) / norm.unsqueeze(-1)  # (..., 4, 4)
    return torch.einsum("...kab,...kj->...jab", by_u, project)


def rigid_jacobians(factors: Sequence[Factor], theta: Tensor) -> list[tuple[Tensor, Tensor | None]]:
    """Values and derivatives of fixed transforms (``RigidTransform``), all in one pass.

    Their value is ``[R(quat_raw) | pos]`` (as the kernel reads them), with ``R``'s
    derivatives by the raw quaternion from :func:`quat_matrix_derivative`.
    """
    values = [
        {**{n: p.detach() for n, p in f.module.named_parameters()}, **f.values(theta)}
        for f in factors
    ]
    quat = torch.stack([v["quat_raw"] for v in values])  # (n, 4)
    pos = torch.stack([v["pos"] for v in values])  # (n, 3)
    rot, d_rot = quat_to_matrix(quat), quat_matrix_derivative(quat)  # (n, 3, 3), (n, 4, 3, 3)
    poses = kernel.affine(rot, pos)  # (n, 3, 4)
    zero = torch.zeros(len(factors), 4, 3, 1, dtype=quat.dtype, device=quat.device)
    d_quat = torch.cat([d_rot, zero], dim=-1)  # (n, 4, 3, 4)
    d_pos = torch.zeros(3, 3, 4, dtype=quat.dtype, device=quat.device)
    d_pos[:, :, 3] = torch.eye(3, dtype=quat.dtype, device=quat.device)
    out = []
    for k, factor in enumerate(factors):
        blocks = [d_quat[k] if name == "quat_raw" else d_pos for name, _, _ in factor.theta]
        out.append((poses[k : k + 1], torch.cat(blocks).unsqueeze(0) if blocks else None))
    return out


def joint_jacobian(
    factor: Factor, theta: Tensor, q: Tensor, derivatives: bool = True
) -> tuple[Tensor, Tensor | None]:
    """Value of a joint's motion and its derivatives by its θ and q columns.

    Args:
        factor: The joint's factor.
        theta: ``(p,)`` geometry at which to evaluate (its other parameters keep their values).
        q: ``(c, n_dof)`` joint coordinates.
        derivatives: Whether to compute the derivatives.

    Returns:
        ``(value, jac)``: ``(m, 3, 4)`` value (``m = 1`` for a joint without DOF, else ``c``),
        and ``(m, n_columns, 3, 4)`` derivatives by :attr:`Factor.theta_columns` then
        :attr:`Factor.q_columns` (a mimic's by its leader's column), or None when there are
        none or ``derivatives`` is False.
    """
    flat = torch.cat([v.reshape(-1) for v in factor.values(theta).values()] + [theta[:0]])
    sizes = [shape.numel() for _, shape, _ in factor.theta]

    def value(pvec: Tensor, qj: Tensor, closed_form: bool = False):
        pieces = pvec.split(sizes)
        names = ["inner." + name for name, _, _ in factor.theta]
        state = {n: v.view(s) for n, v, (_, s, _) in zip(names, pieces, factor.theta, strict=True)}
        return torch.func.functional_call(factor.motion, state, (qj, closed_form))

    if factor.mimic is not None:
        gain, shift = factor.mimic
        qj = gain * q[:, factor.q_columns[0] : factor.q_columns[0] + 1] + shift
    elif factor.q_columns:
        qj = q[:, factor.q_columns[0] : factor.q_columns[-1] + 1]
    else:
        qj = q[:1, :0]  # a joint without DOF: a constant transform
    n = factor.n_columns
    slope = 1.0 if factor.mimic is None else factor.mimic[0]
    if n and derivatives:
        closed = _closed_form(factor, value(flat, qj, closed_form=True), slope)
        if closed is not None:
            return closed
    pieces = value(flat, qj)
    out = _motion(pieces)
    if n == 0 or not derivatives:
        return out, None
    n_theta = flat.numel()
    tangent_p = torch.zeros(n, n_theta, dtype=theta.dtype, device=theta.device)
    tangent_p[:n_theta] = torch.eye(n_theta, dtype=theta.dtype, device=theta.device)
    tangent_q = torch.zeros((n, *qj.shape), dtype=qj.dtype, device=qj.device)
    for k in range(len(factor.q_columns)):
        tangent_q[n_theta + k, :, k] = slope  # a mimic's coordinate moves m× its leader's

    def push(tp: Tensor, tq: Tensor) -> tuple[Tensor, ...]:
        return torch.func.jvp(value, (flat, qj), (tp, tq))[1]

    with FORWARD_AD:
        try:
            tangents = torch.func.vmap(push)(tangent_p, tangent_q)  # each (n, ...)
        except RuntimeError:  # a transform that cannot be vmapped: one pass per column
            columns = [push(tp, tq) for tp, tq in zip(tangent_p, tangent_q, strict=True)]
            tangents = tuple(torch.stack(parts) for parts in zip(*columns, strict=True))
    jac = _motion_tangents(pieces, tangents)  # (n, m, 3, 4)
    return out, jac.expand(n, out.shape[0], 3, 4).movedim(0, 1)


def _closed_form(
    factor: Factor, closed: LinearTermsDerivatives | None, slope: float
) -> tuple[Tensor, Tensor] | None:
    """:func:`joint_jacobian`'s result from a joint's closed-form derivatives.

    None when the joint gives none, or leaves out a parameter in θ.
    """
    if closed is None or any(name not in closed.by_parameter for name, _, _ in factor.theta):
        return None
    pieces = (closed.coeffs, closed.basis, closed.base)
    m, k = closed.coeffs.shape
    n_q = len(factor.q_columns)
    like = closed.basis
    d_coeffs = like.new_zeros(factor.n_columns, m, k)
    d_coeffs[factor.n_columns - n_q :] = slope * closed.coeffs_by_q[:, :, :n_q].permute(2, 0, 1)
    no_q = (like.new_zeros(n_q, k, 3, 4), like.new_zeros(n_q, 3, 4))
    by_theta = [closed.by_parameter[name] for name, _, _ in factor.theta] + [no_q]
    d_basis = torch.cat([d for d, _ in by_theta])
    d_base = torch.cat([d for _, d in by_theta])
    jac = _motion_tangents(pieces, (d_coeffs, d_basis, d_base))  # (n, m, 3, 4)
    return _motion(pieces), jac.movedim(0, 1)
