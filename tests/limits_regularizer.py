"""A third-party regularizer for the model-view tests: penalise encoded angles outside limits.

It uses only kinid's public API, as an out-of-tree plugin would: :meth:`kinid.Regularizer.bind`
resolves the coordinates of ``-R joints=a,b`` (default: every limited coordinate) through
:class:`kinid.ModelView`, and the penalty is the mean over frames of the squared distance of each
of those coordinates outside its ``(lower, upper)`` limits, in units of the coordinate's residual
scale. It records what it was shown so the tests can check it.
"""

from __future__ import annotations

import torch

import kinid


def _names(text: str) -> tuple[str, ...]:
    return tuple(name.strip() for name in text.split(",") if name.strip())


class LimitsRegularizer(kinid.Regularizer):
    """Keep the encoded coordinates inside their joints' limits."""

    name = "limits"
    description = "penalise encoded coordinates outside their joint limits"
    default_weight = 1.0
    option_spec = {"joints": (_names, ())}

    def __init__(self, weight=None, **options) -> None:
        super().__init__(weight, **options)
        self.bound: list[kinid.ModelView] = []
        self.seen: list[kinid.ModelView | None] = []
        self.register_buffer("columns", torch.zeros(0, dtype=torch.long), persistent=False)
        self.register_buffer("lower", torch.zeros(0), persistent=False)
        self.register_buffer("upper", torch.zeros(0), persistent=False)

    def bind(self, model: kinid.ModelView) -> None:
        """Resolve the coordinates to penalise; an unknown name raises UnknownNameError."""
        self.bound.append(model)
        names = self.options["joints"] or tuple(
            coordinate
            for joint in model.joints
            for coordinate, limit in zip(joint.coordinates, joint.limits, strict=True)
            if limit is not None
        )
        columns = [model.column(name) for name in names]
        limits = model.limits()[columns] if columns else torch.zeros(0, 2)
        self.columns = torch.tensor(columns, dtype=torch.long, device=self.columns.device)
        self.lower = limits[:, 0].to(self.lower)
        self.upper = limits[:, 1].to(self.upper)

    def penalty(self, latent: kinid.Latent, context: kinid.RegularizerContext) -> torch.Tensor:
        """Mean over frames of the squared excess beyond the limits (scaled by ``q_scale``)."""
        self.seen.append(context.model)
        q = latent.mean[:, self.columns]
        lower, upper = self.lower.to(q), self.upper.to(q)
        excess = torch.relu(lower - q) + torch.relu(q - upper)
        if context.q_scale is not None:
            excess = excess / context.q_scale[self.columns].to(q)
        return excess.square().sum(-1).mean()


@kinid.hookimpl
def register_regularizers(register):
    """Register :class:`LimitsRegularizer`."""
    register(LimitsRegularizer)
