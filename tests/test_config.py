"""IdentifyConfig: frozen, and its one builder from loose values (CLI, grid, run.json)."""

from __future__ import annotations

import dataclasses
import math

import pytest

import kinid
from kinid.identify.config import IdentifyConfig
from kinid.identify.learning.training import TrainSettings
from kinid.tools.grid import make_grid

from .conftest import REPO


def test_a_configuration_comes_back_from_its_dict():
    config = IdentifyConfig(
        reg="vae",
        reg_weight=0.5,
        encoder_options={"hidden": "64,64"},
        seed=7,
        learn=("axes", "positions"),
        refine=False,
        train=TrainSettings(epochs=3, time_budget=2.5, lr=1e-2, pos_scale=2e-3),
    )
    again = IdentifyConfig.from_options(config.as_dict())
    assert again == config
    assert isinstance(again.learn, tuple) and isinstance(again.train, TrainSettings)


def test_loose_values_are_converted_to_the_field_types():
    config = IdentifyConfig.from_options(
        {
            "epochs": "5",  # a TrainSettings field, given flat
            "lr": 1,
            "learn": "axes, positions",
            "refine": "false",
            "reg_weight": None,
            "encoder_options": ["hidden=32", "activation=tanh"],
            "train": {"batch_size": 64, "epochs": 9},  # the flat epochs wins
        }
    )
    assert config.train.epochs == 5 and config.train.batch_size == 64
    assert config.train.lr == 1.0 and isinstance(config.train.lr, float)
    assert config.learn == ("axes", "positions")
    assert config.refine is False and config.reg_weight is None
    assert config.encoder_options == {"hidden": "32", "activation": "tanh"}


@pytest.mark.parametrize(
    ("options", "fragments"),
    [
        ({"epoch": 3}, ["unknown configuration option 'epoch'", "epochs", "warmup_epochs"]),
        ({"seed": 1.5}, ["seed", "expected int", "1.5"]),
        ({"refine": "maybe"}, ["refine", "expected bool"]),
        ({"lr": True}, ["lr", "expected float"]),
        ({"reg": 3}, ["reg", "expected str"]),
        ({"encoder_options": ["hidden"]}, ["encoder_options", "KEY=VALUE"]),
        ({"val_fraction": 1.0}, ["--val-fraction must be in [0, 1)"]),  # validated
        ({"init": "magic"}, ["--init must be one of auto, file, functional"]),
    ],
)
def test_bad_values_are_refused_with_what_is_wrong(options, fragments):
    with pytest.raises(kinid.ConfigError) as info:
        IdentifyConfig.from_options(options)
    for fragment in fragments:
        assert fragment in str(info.value)


def test_a_configuration_is_frozen():
    config = IdentifyConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.seed = 3  # type: ignore[misc]
    assert dataclasses.replace(config, seed=3).seed == 3
    assert math.isclose(IdentifyConfig.from_options({}).val_fraction, config.val_fraction)


def test_a_grid_with_a_bad_option_fails_before_it_runs(tmp_path):
    robots, data = [REPO / "models" / "knee_1dof.urdf"], tmp_path / "data.npz"
    with pytest.raises(kinid.ConfigError, match="unknown configuration option 'epoch'"):
        make_grid(robots, data, ["ae"], 2, tmp_path, config={"epoch": 2})
    tasks = make_grid(robots, data, ["ae", "ica"], 1, tmp_path, config={"epochs": "2"})
    assert [t.reg for t in tasks] == ["ae", "ica"]
