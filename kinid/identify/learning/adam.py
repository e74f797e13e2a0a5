"""Adam, the optimizer of every training loop, without torch.optim's start-up cost.

``torch.optim.Optimizer`` imports ``torch._dynamo`` (about a second on a laptop CPU) the first
time one is made, a large share of a run that takes seconds. This is the same algorithm with the
same arithmetic as ``torch.optim.Adam``'s single-tensor path (the one torch takes for CPU tensors):
the same parameters reach the same values bit for bit, and the state dict has the same layout,
so checkpoints written by either load in the other.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch

__all__ = ["Adam"]

_TORCH_GROUP_KEYS = {
    "weight_decay": 0,
    "amsgrad": False,
    "maximize": False,
    "foreach": None,
    "capturable": False,
    "differentiable": False,
    "fused": None,
    "decoupled_weight_decay": False,
}
"""The settings ``torch.optim.Adam`` keeps per group, at the values this optimizer implements."""


class Adam:
    """Adam (Kingma & Ba) over parameter groups, no weight decay, no amsgrad.

    Args:
        params: Tensors, or groups (dicts with ``"params"`` and any of ``lr``, ``betas``,
            ``eps`` and extra keys the caller keeps there, such as ``base_lr``).
        lr: Learning rate of the groups that do not give one.
        betas: Decay rates of the first and second moment estimates.
        eps: Added to the denominator.

    Raises:
        ValueError: No parameters, or a parameter in two groups.
    """

    def __init__(
        self,
        params: Iterable[torch.Tensor] | Iterable[dict[str, Any]],
        lr: float = 1e-3,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        groups = list(params)
        if not groups:
            raise ValueError("Adam got an empty parameter list")
        if not isinstance(groups[0], dict):
            groups = [{"params": groups}]
        defaults = {"lr": lr, "betas": tuple(betas), "eps": eps}
        self.param_groups: list[dict[str, Any]] = []
        self.state: dict[torch.Tensor, dict[str, torch.Tensor]] = {}
        seen: set[int] = set()
        for group in groups:
            group = {**defaults, **group, "params": list(group["params"])}
            for p in group["params"]:
                if id(p) in seen:
                    raise ValueError("a parameter appears in more than one Adam group")
                seen.add(id(p))
            self.param_groups.append(group)

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Clear every parameter's gradient (drop it, or zero it in place)."""
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                if set_to_none:
                    p.grad = None
                else:
                    p.grad.detach_()
                    p.grad.zero_()

    @torch.no_grad()
    def step(self) -> None:
        """One update of every parameter that has a gradient."""
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            lr, eps = group["lr"], group["eps"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                grad = p.grad
                state = self.state.get(p)
                if state is None:
                    state = self.state[p] = {
                        "step": torch.tensor(0.0),
                        "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                        "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                    }
                state["step"] += 1
                step = state["step"].item()
                exp_avg, exp_avg_sq = state["exp_avg"], state["exp_avg_sq"]
                exp_avg.lerp_(grad, 1 - beta1)
                exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
                step_size = lr / (1 - beta1**step)
                denom = (exp_avg_sq.sqrt() / (1 - beta2**step) ** 0.5).add_(eps)
                p.addcdiv_(exp_avg, denom, value=-step_size)

    def state_dict(self) -> dict[str, Any]:
        """The moments and settings, parameters named by their position (torch's layout)."""
        index: dict[int, int] = {}
        groups = []
        for group in self.param_groups:
            ids = []
            for p in group["params"]:
                index.setdefault(id(p), len(index))
                ids.append(index[id(p)])
            settings = {k: v for k, v in group.items() if k != "params"}
            groups.append({**_TORCH_GROUP_KEYS, **settings, "params": ids})
        state = {}
        for group in self.param_groups:
            for p in group["params"]:
                if p in self.state:
                    state[index[id(p)]] = dict(self.state[p])
        return {"state": state, "param_groups": groups}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Take the state of :meth:`state_dict` (or of ``torch.optim.Adam``'s) for these groups.

        The tensors are used as given (copy the dict first to keep it unchanged).

        Raises:
            ValueError: The groups differ in number or size from this optimizer's, or use a
                setting of torch's Adam this one does not implement (weight decay, amsgrad...).
        """
        saved = state_dict["param_groups"]
        if len(saved) != len(self.param_groups) or any(
            len(a["params"]) != len(b["params"])
            for a, b in zip(saved, self.param_groups, strict=True)
        ):
            raise ValueError("the saved optimizer state has other parameter groups than this one")
        for saved_group in saved:
            for key, default in _TORCH_GROUP_KEYS.items():
                if saved_group.get(key, default) != default:
                    raise ValueError(f"the saved optimizer state uses {key}={saved_group[key]!r}")
        self.state = {}
        for saved_group, group in zip(saved, self.param_groups, strict=True):
            for key, value in saved_group.items():
                if key == "params" or key in _TORCH_GROUP_KEYS:
                    continue
                group[key] = tuple(value) if key == "betas" else value
            for position, p in zip(saved_group["params"], group["params"], strict=True):
                entry = state_dict["state"].get(position)
                if entry is None:
                    continue
                self.state[p] = {
                    "step": torch.as_tensor(entry["step"], dtype=torch.float32).reshape(()),
                    "exp_avg": entry["exp_avg"].to(p),
                    "exp_avg_sq": entry["exp_avg_sq"].to(p),
                }
