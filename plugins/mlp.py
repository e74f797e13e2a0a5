"""The ``mlp`` encoder: a multilayer perceptron from measured poses to joint coordinates.

Defaults improve on the reference in ways that keep its architecture: inputs are the tracked
poses in the anchor's measured frame (``input=relative``), standardised over the training frames
(``normalize=true``), with a measured/missing flag per body; the output is linear around the
model's pose (no saturating squashing). The reference variant is
``--encoder-option input=world --encoder-option normalize=false``.

Options: ``hidden`` (widths, default ``256,256,128,64``), ``activation`` (``leaky_relu``,
``relu``, ``tanh``, ``elu``, ``silu``), ``input`` (``relative`` or ``world``), ``normalize``,
``precision`` (``float32``, the default and twice as fast on a CPU, or ``float64``; the network's
output is added to the model's pose in the run's precision either way).
"""

from __future__ import annotations

import torch
from torch import Tensor

import kinid
from kinid.dataset import Batch
from kinid.encoder import Encoder, EncoderContext, Latent
from kinid.options import as_bool, as_int_tuple, parse_options

ACTIVATIONS = {
    "leaky_relu": torch.nn.LeakyReLU,
    "relu": torch.nn.ReLU,
    "tanh": torch.nn.Tanh,
    "elu": torch.nn.ELU,
    "silu": torch.nn.SiLU,
}


def _choice(valid):
    def parse(text: str) -> str:
        if text not in valid:
            raise ValueError(f"expected one of {', '.join(valid)}")
        return text

    return parse


OPTIONS = {
    "hidden": (as_int_tuple, (256, 256, 128, 64)),
    "activation": (_choice(tuple(ACTIVATIONS)), "leaky_relu"),
    "input": (_choice(("relative", "world")), "relative"),
    "normalize": (as_bool, True),
    "precision": (_choice(("float32", "float64")), "float32"),
}


class MLPEncoder(Encoder):
    """Neural inverse kinematics: flattened ``[R | t]`` of every tracked body → q."""

    name = "mlp"
    description = "MLP on the flattened poses (the reference's 256-256-128-64 LeakyReLU network)"

    def __init__(self, context: EncoderContext, **options: str) -> None:
        super().__init__(context)
        self.options = parse_options("encoder 'mlp'", options, OPTIONS)
        features = self._features(context.train)
        self.n_features = features.shape[1]
        if self.options["normalize"]:
            mean = features.mean(0)
            std = features.std(0).clamp(min=1e-6)
        else:
            mean = torch.zeros(self.n_features, dtype=features.dtype)
            std = torch.ones(self.n_features, dtype=features.dtype)
        net_dtype = getattr(torch, self.options["precision"])
        self.register_buffer("input_mean", mean.to(net_dtype))
        self.register_buffer("input_std", std.to(net_dtype))
        layers: list[torch.nn.Module] = []
        width = self.n_features
        for hidden in self.options["hidden"]:
            layers += [torch.nn.Linear(width, hidden), ACTIVATIONS[self.options["activation"]]()]
            width = hidden
        self.body = torch.nn.Sequential(*layers)
        outputs = context.n_dof * (2 if context.variational else 1)
        self.head = torch.nn.Linear(width, outputs)
        with torch.no_grad():  # start at the model's pose with small, unsaturated outputs
            self.head.weight.mul_(0.01)
            self.head.bias.zero_()
            if context.variational:
                self.head.bias[context.n_dof :] = -6.0  # σ ≈ 0.05 rad
        self.to(net_dtype)
        self.register_buffer("q_center", context.q_center.to(context.dtype))

    def _features(self, batch: Batch) -> Tensor:
        poses = batch.relative if self.options["input"] == "relative" else batch.world
        flags = batch.mask.to(poses.dtype)
        return torch.cat([poses.flatten(1), flags], dim=1)

    def forward(self, batch: Batch) -> Latent:
        x = (self._features(batch).to(self.input_mean.dtype) - self.input_mean) / self.input_std
        out = self.head(self.body(x)).to(self.q_center.dtype)
        n = self.context.n_dof
        mean = self.q_center + out[:, :n]
        logvar = out[:, n:] if self.context.variational else None
        return Latent(mean=mean, logvar=logvar)


@kinid.hookimpl
def register_encoders(register):
    """Register the MLP encoder."""
    register(MLPEncoder)
