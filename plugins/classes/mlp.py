"""The ``mlp`` encoder: multilayer perceptrons from measured poses to joint coordinates.

The reference's network is one MLP (hidden widths 256, 256, 128, 64, LeakyReLU) on the flattened
4×4 world poses of every tracked body. The defaults keep that architecture but feed it better:

- ``input=tree`` (default): each tracked body's pose relative to the nearest tracked body above it
  in the model tree, as its rotation vector (in which a hinge angle is nearly linear), rotation
  matrix and translation. ``input=relative`` uses the poses in the anchor's frame,
  ``input=world`` the raw world poses.
- ``scope=subtree`` (default, needs ``input=tree``): one network per tracked body, predicting the
  joints between it and its tracked parent from the poses of that body and of the tracked bodies
  below it (which the joints also move); all of them run as one batched computation. A joint's
  angle cannot then depend on unrelated bodies (the other finger), which is what makes a single
  network on every pose overfit short recordings. ``scope=local`` reads only the body itself.
  Joints that do not sit between one pair of tracked bodies are predicted by a network on all
  inputs. ``scope=all`` is one network on all inputs.
- Inputs are standardised over the training frames (``normalize=true``) and carry a
  measured/missing flag per body; the output is linear around the model's pose (no saturating
  squashing).

The reference variant is ``-E input=world -E scope=all -E normalize=false``. Other options:
``hidden`` (widths per network; default the reference's ``256,256,128,64``, or
:data:`REFINED_HIDDEN` ``128,128,64`` when a refinement follows: the network then only has to
reproduce the refined angles, which the narrower one does as well, on the real hand a validation
MSE of 5.35e-5 against 5.34e-5, at a third of the cost per step), ``activation`` (``leaky_relu``,
``relu``, ``tanh``, ``elu``, ``silu``), ``precision`` (``float32``, the default and twice as
fast on a CPU, or ``float64``; the output is added to the model's pose in the run's precision
either way).
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import Tensor

from kinid.errors import ConfigError
from kinid.geometry import so3_log
from kinid.identify.batch import Batch
from kinid.identify.learning.encoder import Encoder, EncoderContext, Latent
from kinid.options import as_bool, as_int_tuple, parse_options

ACTIVATIONS = {
    "leaky_relu": torch.nn.LeakyReLU,
    "relu": torch.nn.ReLU,
    "tanh": torch.nn.Tanh,
    "elu": torch.nn.ELU,
    "silu": torch.nn.SiLU,
}
REFINED_HIDDEN = (128, 128, 64)
"""Hidden widths when a refinement follows (the reference's ``256,256,128,64`` otherwise)."""
TREE_BLOCK = 15
"""Tree features per body: rotation vector (3), rotation matrix (9), translation (3)."""
MAX_CACHED = 20_000_000
"""Largest table of the training frames' inputs (entries) kept instead of recomputed per step."""


def _choice(valid):
    def parse(text: str) -> str:
        if text not in valid:
            raise ValueError(f"expected one of {', '.join(valid)}")
        return text

    return parse


OPTIONS = {
    "hidden": (as_int_tuple, (256, 256, 128, 64)),
    "activation": (_choice(tuple(ACTIVATIONS)), "leaky_relu"),
    "input": (_choice(("tree", "relative", "world")), "tree"),
    "scope": (_choice(("subtree", "local", "all")), "subtree"),
    "normalize": (as_bool, True),
    "precision": (_choice(("float32", "float64")), "float32"),
}


MAX_PARAMETERS = 20_000_000
"""Largest encoder (weights and biases, all networks) ``-E hidden=`` may ask for: refused above,
before anything is allocated (20 M parameters are 160 MB in float64, more with Adam's state)."""


def _check_size(hidden, networks: list[tuple[int, int, int]], itemsize: int) -> None:
    """Refuse networks of more than :data:`MAX_PARAMETERS` parameters, naming the size.

    Args:
        hidden: The hidden widths.
        networks: ``(groups, inputs, outputs)`` of each grouped network.
        itemsize: Bytes per parameter.

    Raises:
        ConfigError: Too many parameters.
    """
    total = 0
    for groups, n_in, n_out in networks:
        widths = [n_in, *hidden, n_out]
        total += groups * sum(a * b + b for a, b in itertools.pairwise(widths))
    if total > MAX_PARAMETERS:
        raise ConfigError(
            f"encoder 'mlp': hidden={','.join(map(str, hidden))} makes {total:,} parameters "
            f"({total * itemsize / 1e9:.1f} GB); at most {MAX_PARAMETERS:,} are allowed"
        )


class GroupedMLP(torch.nn.Module):
    """``G`` independent MLPs of equal shape evaluated together with batched matmuls.

    Input ``(G, b, n_in)``, output ``(G, b, n_out)``.
    """

    def __init__(self, groups: int, n_in: int, hidden, n_out: int, activation) -> None:
        super().__init__()
        widths = [n_in, *hidden, n_out]
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        for a, b in zip(widths[:-1], widths[1:], strict=True):
            bound = 1.0 / math.sqrt(a)
            self.weights.append(
                torch.nn.Parameter(torch.empty(groups, a, b).uniform_(-bound, bound))
            )
            self.biases.append(
                torch.nn.Parameter(torch.empty(groups, 1, b).uniform_(-bound, bound))
            )
        self.activation = activation()

    def forward(self, x: Tensor) -> Tensor:
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(bias, x, weight)
            if i < last:
                x = self.activation(x)
        return x

    def scale_output(self, factor: float, bias: float | Tensor = 0.0) -> None:
        """Shrink the last layer (small initial outputs) and set its bias."""
        with torch.no_grad():
            self.weights[-1].mul_(factor)
            self.biases[-1].copy_(torch.as_tensor(bias).expand_as(self.biases[-1]))


class MLPEncoder(Encoder):
    """Neural inverse kinematics: tracked poses → q."""

    name = "mlp"
    description = "MLP neural IK (the reference's 256-256-128-64 LeakyReLU network)"

    def __init__(self, context: EncoderContext, **options: str) -> None:
        super().__init__(context)
        self.options = parse_options("encoder 'mlp'", options, OPTIONS)
        if context.refined and "hidden" not in options:
            self.options["hidden"] = REFINED_HIDDEN
        scope = self.options["scope"]
        if scope != "all" and self.options["input"] != "tree":
            if "scope" in options:
                raise ConfigError(f"encoder 'mlp': scope={scope} needs input=tree (or scope=all)")
            self.options["scope"] = scope = "all"
        net_dtype = getattr(torch, self.options["precision"])
        activation = ACTIVATIONS[self.options["activation"]]
        hidden = self.options["hidden"]
        n_dof, per_dof = context.n_dof, 2 if context.variational else 1
        features = self._features(context.train)
        if self.options["normalize"]:
            mean, std = features.mean(0), features.std(0).clamp(min=1e-6)
        else:
            mean, std = torch.zeros(features.shape[1]), torch.ones(features.shape[1])
        self.register_buffer("input_mean", mean.to(net_dtype))
        self.register_buffer("input_std", std.to(net_dtype))
        # the training frames' poses and their inputs, reused while the batches hold those poses
        cache = features.numel() <= MAX_CACHED
        self._train = context.train if cache else None
        self._train_inputs = features.to(net_dtype) if cache else None
        # which DOFs each local network predicts
        owners = context.dof_bodies if scope != "all" else []
        bodies = sorted({b for b in owners if b >= 0})
        self.local_bodies = bodies
        self.local_columns = [[d for d, b in enumerate(owners) if b == body] for body in bodies]
        self.global_columns = [d for d in range(n_dof) if d >= len(owners) or owners[d] < 0]
        init_logvar = -6.0  # σ ≈ 0.05 rad
        n_features = features.shape[1]
        local_out = max((len(c) for c in self.local_columns), default=0) * per_dof
        _check_size(
            hidden,
            [(len(bodies), n_features, local_out)] * bool(bodies)
            + [(1, n_features, len(self.global_columns) * per_dof)] * bool(self.global_columns),
            torch.finfo(net_dtype).bits // 8,
        )
        if bodies:
            n_bodies = context.n_bodies
            seen = self._visible(bodies, n_bodies, scope)  # (G, n_bodies) bool
            columns = torch.zeros(len(bodies), features.shape[1])
            for g in range(len(bodies)):
                for body in torch.nonzero(seen[g]).flatten().tolist():
                    columns[g, body * TREE_BLOCK : (body + 1) * TREE_BLOCK] = 1.0
                    columns[g, n_bodies * TREE_BLOCK + body] = 1.0
            self.register_buffer("group_inputs", columns.unsqueeze(1))  # (G, 1, n_features)
            width = max(len(c) for c in self.local_columns)
            bias = torch.zeros(width * per_dof)
            bias[width:] = init_logvar
            self.local = GroupedMLP(
                len(bodies), features.shape[1], hidden, width * per_dof, activation
            )
            self.local.scale_output(0.01, bias)
            self.local_width = width
        if self.global_columns:
            k = len(self.global_columns)
            bias = torch.zeros(k * per_dof)
            bias[k:] = init_logvar
            self.full = GroupedMLP(1, features.shape[1], hidden, k * per_dof, activation)
            self.full.scale_output(0.01, bias)
        self.to(net_dtype)
        self.register_buffer("q_center", context.q_center.to(context.dtype))
        self.register_buffer("q_scale", torch.ones_like(self.q_center))

    def _visible(self, bodies: list[int], n_bodies: int, scope: str) -> Tensor:
        """Which tracked bodies each local network reads: its own, or its tracked subtree."""
        parents = self.context.tracked_parents or [-1] * n_bodies
        seen = torch.zeros(len(bodies), n_bodies, dtype=torch.bool)
        for g, body in enumerate(bodies):
            for other in range(n_bodies):
                walk = other
                while walk >= 0 and walk != body and scope == "subtree":
                    walk = parents[walk]
                seen[g, other] = walk == body
        return seen

    def _features(self, batch: Batch) -> Tensor:
        flags = batch.mask.to(batch.world.dtype)
        if self.options["input"] == "tree":
            return torch.cat([self._tree_features(batch), flags], dim=1)
        poses = batch.relative if self.options["input"] == "relative" else batch.world
        return torch.cat([poses.flatten(1), flags], dim=1)

    def _tree_features(self, batch: Batch) -> Tensor:
        """Per body: rotation vector, rotation matrix and translation in its tracked parent."""
        world = batch.world
        parents = self.context.tracked_parents or [-1] * world.shape[1]
        features = []
        for index, parent in enumerate(parents):
            pose = world[:, index]
            mask = batch.mask[:, index]
            if parent >= 0:
                ref = world[:, parent]
                rot_t = ref[..., :3].transpose(-1, -2)
                rot = rot_t @ pose[..., :3]
                trans = (rot_t @ (pose[..., 3] - ref[..., 3]).unsqueeze(-1)).squeeze(-1)
                mask = mask & batch.mask[:, parent]
            else:
                rot, trans = pose[..., :3], pose[..., 3]
            block = torch.cat([so3_log(rot), rot.flatten(1), trans], dim=1)
            features.append(block * mask.unsqueeze(1).to(block.dtype))
        return torch.cat(features, dim=1)

    def _inputs(self, batch: Batch) -> Tensor:
        """The network's inputs of ``batch``.

        Training frames take theirs from the table built at the start, when the batch holds
        exactly their poses (a caller may pass edited or other poses).
        """
        cached, train = self._train_inputs, self._train
        index = batch.index
        if cached is not None and train is not None and len(batch) and bool((index >= 0).all()):
            rows = index.to(train.world.device)
            same = torch.equal(batch.world, train.world[rows].to(batch.world))
            if same and torch.equal(batch.mask, train.mask[rows].to(batch.mask)):
                return (cached[rows].to(self.input_mean.device) - self.input_mean) / self.input_std
        features = self._features(batch).to(self.input_mean.dtype)
        return (features - self.input_mean) / self.input_std

    def forward(self, batch: Batch) -> Latent:
        x = self._inputs(batch)
        b, n_dof = x.shape[0], self.context.n_dof
        variational = self.context.variational
        mean = torch.zeros(b, n_dof, dtype=self.q_center.dtype, device=self.q_center.device)
        logvar = torch.zeros_like(mean) if variational else None
        if self.local_bodies:
            out = self.local(x.unsqueeze(0) * self.group_inputs).to(mean.dtype)  # (G, b, w·k)
            width = self.local_width
            for g, columns in enumerate(self.local_columns):
                mean[:, columns] = mean[:, columns] + out[g, :, : len(columns)]
                if variational:
                    logvar[:, columns] = out[g, :, width : width + len(columns)]
        if self.global_columns:
            out = self.full(x.unsqueeze(0))[0].to(mean.dtype)
            k = len(self.global_columns)
            mean[:, self.global_columns] = mean[:, self.global_columns] + out[:, :k]
            if variational:
                logvar[:, self.global_columns] = out[:, k:]
        return Latent(mean=self.q_center + self.q_scale * mean, logvar=logvar)

    def reparametrize(self, scale: Tensor, offset: Tensor) -> bool:
        with torch.no_grad():
            self.q_center.mul_(scale.to(self.q_center)).add_(offset.to(self.q_center))
            self.q_scale.mul_(scale.to(self.q_scale))
        return True
