"""What a checkpoint saves of a run is what IdentifyRun declares, and it loads back exactly."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
import torch

import kinid
from kinid.identify.config import IdentifyConfig
from kinid.identify.learning.training import HistoryRow, TrainOutcome, TrainSettings
from kinid.identify.run import CHECKPOINT, DEFAULT_STAGES, IdentifyRun, Saved, identify
from kinid.runs.state import load_run_state, pack, run_state, unpack
from kinid.tools.simulate import simulate

from .conftest import KNEE

CONFIG = IdentifyConfig(seed=5, warmup_epochs=2, train=TrainSettings(epochs=0, batch_size=64))


@pytest.fixture(scope="module")
def recording():
    rec, _, _ = simulate(kinid.load_robot(KNEE), 300, noise_mm=0.3, noise_deg=0.1, seed=2)
    return rec


class _Widen:
    """A stage that changes a plain joint attribute, as the gauge stage does for a flipped axis."""

    name = "widen"

    def run(self, run):
        run.model.joint("knee_flexion").range = (-1.0, 2.5)


def _through_a_file(state: dict) -> dict:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def test_a_checkpoint_holds_the_declared_fields_and_nothing_else(recording):
    run = identify(kinid.load_robot(KNEE), recording, CONFIG, stages=DEFAULT_STAGES[:2])
    fields = dataclasses.fields(IdentifyRun)
    declared = {f.name: f.metadata[CHECKPOINT] for f in fields if CHECKPOINT in f.metadata}
    assert {n for n, kind in declared.items() if kind is Saved.MODULE} == {
        "chain",
        "encoder",
        "regularizer",
    }
    assert declared["model"] is Saved.JOINT_LIMITS and declared["generator"] is Saved.GENERATOR
    for given in ("recording", "config", "dataset", "geometry", "progress", "checkpoint"):
        assert given not in declared  # given by the caller, rebuilt by prepare, or callbacks
    state = _through_a_file(run_state(run))  # weights_only: plain values only
    assert set(state["fields"]) == set(declared)
    limits = state["fields"]["model"]["knee_flexion"]
    assert limits["range"] == run.model.joint("knee_flexion").range


def test_the_declared_state_loads_into_a_run_prepare_rebuilt(recording):
    stages = (*DEFAULT_STAGES[:2], _Widen())
    first = identify(kinid.load_robot(KNEE), recording, CONFIG, stages=stages)
    first.encoder.eval()  # a mode is state too
    state = _through_a_file(run_state(first))
    second = identify(kinid.load_robot(KNEE), recording, CONFIG, stages=DEFAULT_STAGES[:1])
    assert second.model.joint("knee_flexion").range != (-1.0, 2.5)
    load_run_state(second, state)
    assert second.model.joint("knee_flexion").range == (-1.0, 2.5)
    for name in ("chain", "encoder", "regularizer"):
        mine, theirs = getattr(first, name).state_dict(), getattr(second, name).state_dict()
        assert mine.keys() == theirs.keys()
        for key in mine:
            assert torch.equal(mine[key], theirs[key]), f"{name}.{key}"
    assert not second.encoder.training and second.chain.training
    assert torch.equal(second.generator.get_state(), first.generator.get_state())
    assert second.warmup == first.warmup and second.start_metrics == first.start_metrics
    assert second.initial_guess == first.initial_guess


def test_values_are_packed_to_plain_data_and_back():
    row = HistoryRow(1, 5, 0.1, 1e-3, 2.0, 2.5, 1e-4, 2e-4, 0.5, 0.2)
    value = {
        "array": np.arange(6.0).reshape(2, 3),
        "tuple": (1, 2.5, None),
        "outcome": TrainOutcome(history=[row], best_epoch=1, stop_reason="time budget"),
        "scalar": np.float32(1.5),
    }
    packed = _through_a_file({"v": pack(value, "value")})["v"]
    again = unpack(packed, torch.device("cpu"))
    assert np.array_equal(again["array"], value["array"]) and again["tuple"] == (1, 2.5, None)
    assert again["outcome"] == value["outcome"] and again["scalar"] == 1.5
    with pytest.raises(TypeError, match=r"value\['bad'\]: cannot checkpoint a object"):
        pack({"bad": object()}, "value")


def test_a_checkpoint_written_before_identify_was_split_names_old_module_paths_and_loads():
    """Checkpoints of kinid before the split (``kinid.identify.training:...``) still unpack."""
    row = HistoryRow(1, 5, 0.1, 1e-3, 2.0, 2.5, 1e-4, 2e-4, 0.5, 0.2)
    outcome = TrainOutcome(history=[row], best_epoch=1, stop_reason="epochs")
    packed = _through_a_file({"v": pack(outcome, "value")})["v"]
    old = dict(packed)
    for value in (old, *old["fields"]["history"]):
        if isinstance(value, dict) and "__kinid_dataclass__" in value:
            module, _, name = value["__kinid_dataclass__"].partition(":")
            assert module == "kinid.identify.learning.train_state"
            value["__kinid_dataclass__"] = f"kinid.identify.train_state:{name}"
    assert unpack(old, torch.device("cpu")) == outcome
