"""kinid's Adam: torch.optim.Adam's arithmetic bit for bit, and its state-dict layout."""

from __future__ import annotations

import copy

import pytest
import torch

from kinid.identify.learning.adam import Adam


def _problem(seed: int, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    a = torch.nn.Parameter(torch.randn(5, 3, generator=g, dtype=dtype))
    b = torch.nn.Parameter(torch.randn(4, generator=g, dtype=dtype))
    target = torch.randn(5, 3, generator=g, dtype=dtype)
    return [a, b], target


def _loss(params, target):
    a, b = params
    return ((a.sin() - target).square().sum() + b.square().sum() * a.sum()).square()


def _steps(optimizer, params, target, n, lrs=None):
    for k in range(n):
        for group in optimizer.param_groups:
            group["lr"] = (lrs or [1e-2])[k % len(lrs or [1e-2])] * group.get("scale", 1.0)
        optimizer.zero_grad(set_to_none=True)
        _loss(params, target).backward()
        optimizer.step()


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_same_values_as_torch_adam_bit_for_bit(dtype):
    ours, target = _problem(0, dtype)
    theirs = [torch.nn.Parameter(p.detach().clone()) for p in ours]
    groups = lambda ps: [{"params": [ps[0]], "scale": 1.0}, {"params": [ps[1]], "scale": 0.3}]  # noqa: E731
    mine, torch_adam = Adam(groups(ours)), torch.optim.Adam(groups(theirs))
    _steps(mine, ours, target, 25, lrs=[1e-2, 3e-3])
    _steps(torch_adam, theirs, target, 25, lrs=[1e-2, 3e-3])
    for a, b in zip(ours, theirs, strict=True):
        assert torch.equal(a, b)


def test_state_dicts_load_both_ways_and_training_goes_on_the_same():
    ours, target = _problem(1)
    theirs = [torch.nn.Parameter(p.detach().clone()) for p in ours]
    mine, torch_adam = Adam(ours, lr=1e-2), torch.optim.Adam(theirs, lr=1e-2)
    _steps(mine, ours, target, 7)
    _steps(torch_adam, theirs, target, 7)
    # swap states: a checkpoint written by either resumes in the other
    swapped_mine = Adam(ours, lr=1e-2)
    swapped_mine.load_state_dict(copy.deepcopy(torch_adam.state_dict()))
    swapped_torch = torch.optim.Adam(theirs, lr=1e-2)
    swapped_torch.load_state_dict(copy.deepcopy(mine.state_dict()))
    _steps(swapped_mine, ours, target, 5)
    _steps(swapped_torch, theirs, target, 5)
    for a, b in zip(ours, theirs, strict=True):
        assert torch.equal(a, b)


def test_a_parameter_without_a_gradient_is_left_alone():
    (a, b), target = _problem(2)
    before = b.detach().clone()
    optimizer = Adam([a, b])
    optimizer.zero_grad()
    a.sin().sum().backward()  # b has no gradient
    optimizer.step()
    assert torch.equal(b, before) and b not in optimizer.state


def test_bad_groups_are_refused():
    (a, b), _ = _problem(3)
    with pytest.raises(ValueError, match="empty"):
        Adam([])
    with pytest.raises(ValueError, match="more than one"):
        Adam([{"params": [a]}, {"params": [a, b]}])
    optimizer = Adam([{"params": [a]}, {"params": [b]}])
    with pytest.raises(ValueError, match="other parameter groups"):
        optimizer.load_state_dict(Adam([a, b]).state_dict())


def test_a_torch_state_with_a_setting_it_does_not_implement_is_refused():
    (a, b), _ = _problem(4)
    state = torch.optim.Adam([a, b], weight_decay=0.1).state_dict()
    with pytest.raises(ValueError, match="weight_decay"):
        Adam([a, b]).load_state_dict(state)
