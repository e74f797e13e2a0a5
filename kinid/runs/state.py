"""A run's declared state as plain tensors and containers (``weights_only``-safe), and back.

What is saved is declared on :class:`kinid.identify.run.IdentifyRun`: every field whose
``metadata[CHECKPOINT]`` is a :class:`kinid.identify.run.Saved` kind, packed as that kind says
(a module's ``state_dict`` and mode, a generator's state, a model's joint limits, a value). The
process's random generators (torch's, CUDA's, numpy's and Python's global ones) are saved with
them. :func:`run_state` packs, :func:`load_run_state` loads into a run whose structure
``prepare`` rebuilt.
"""

from __future__ import annotations

import dataclasses
import importlib
import random
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from kinid.identify.run import CHECKPOINT, IdentifyRun, Saved
from kinid.model.kinematic_model import KinematicModel

__all__ = ["load_run_state", "pack", "rng_state", "run_state", "set_rng_state", "unpack"]

_NDARRAY = "__kinid_ndarray__"
_DATACLASS = "__kinid_dataclass__"
_TRUSTED = ("kinid", "kinid_plugins")
"""Packages whose dataclasses a checkpoint may rebuild."""
# modules that moved when kinid/identify/ was split by concept: a checkpoint written before
# names its dataclasses by the old paths
_MOVED_MODULES = {
    "kinid.identify.functional": "kinid.identify.start.functional",
    "kinid.identify.functional_start": "kinid.identify.start.functional_start",
    "kinid.identify.calibration_start": "kinid.identify.start.calibration_start",
    "kinid.identify.restarts": "kinid.identify.start.restarts",
    "kinid.identify.explore": "kinid.identify.start.explore",
    "kinid.identify.adam": "kinid.identify.learning.adam",
    "kinid.identify.dataset": "kinid.identify.learning.dataset",
    "kinid.identify.encoder": "kinid.identify.learning.encoder",
    "kinid.identify.encoder_fit": "kinid.identify.learning.encoder_fit",
    "kinid.identify.regularizer": "kinid.identify.learning.regularizer",
    "kinid.identify.training": "kinid.identify.learning.training",
    "kinid.identify.train_state": "kinid.identify.learning.train_state",
    "kinid.identify.refine": "kinid.identify.refinement.refine",
    "kinid.identify.refine_settings": "kinid.identify.refinement.refine_settings",
    "kinid.identify.arrow": "kinid.identify.refinement.arrow",
    "kinid.identify.anderson": "kinid.identify.refinement.anderson",
    "kinid.identify.jacobian_blocks": "kinid.identify.refinement.jacobian_blocks",
    "kinid.identify.geometry_jacobian": "kinid.identify.refinement.geometry_jacobian",
    "kinid.identify.local_jacobians": "kinid.identify.refinement.local_jacobians",
    "kinid.identify.forward_ad": "kinid.identify.refinement.forward_ad",
    "kinid.identify.ik": "kinid.identify.refinement.ik",
    "kinid.identify.frame_rescue": "kinid.identify.refinement.frame_rescue",
    "kinid.identify.residual_weights": "kinid.identify.refinement.residual_weights",
    "kinid.identify.uncertainty": "kinid.identify.uncertainty.standard_errors",
    "kinid.identify.diagnostics": "kinid.identify.uncertainty.diagnostics",
    "kinid.identify.joint_geometry": "kinid.identify.uncertainty.joint_geometry",
    "kinid.identify.readings_report": "kinid.identify.uncertainty.readings_report",
    "kinid.identify.gauge": "kinid.identify.gauges.canonical",
    "kinid.identify.calibration_gauge": "kinid.identify.gauges.calibration",
}


def run_state(run: IdentifyRun) -> dict:
    """The declared fields of ``run`` (by name) and the global random generators' states."""
    fields = {}
    for f in dataclasses.fields(run):
        kind = f.metadata.get(CHECKPOINT)
        if kind is not None:
            fields[f.name] = _PACKERS[kind](getattr(run, f.name), f"run.{f.name}")
    return {"fields": fields, "rng": rng_state()}


def load_run_state(run: IdentifyRun, state: dict) -> None:
    """Load a :func:`run_state` into ``run`` (its structure rebuilt by ``prepare``)."""
    device = torch.device(run.config.device)
    saved = state["fields"]
    for f in dataclasses.fields(run):
        kind = f.metadata.get(CHECKPOINT)
        if kind is not None and f.name in saved:
            value = _LOADERS[kind](getattr(run, f.name), saved[f.name], device)
            setattr(run, f.name, value)
    set_rng_state(state["rng"])


# --- the kinds ---------------------------------------------------------------------------------


def _pack_module(module: torch.nn.Module | None, where: str) -> dict | None:
    if module is None:
        return None
    return {"state_dict": module.state_dict(), "training": module.training}


def _load_module(module: torch.nn.Module | None, saved: dict | None, device) -> Any:
    if module is not None and saved is not None:
        module.load_state_dict(saved["state_dict"])
        module.train(saved["training"])
    return module


def _pack_generator(generator: torch.Generator | None, where: str) -> torch.Tensor | None:
    return None if generator is None else generator.get_state()


def _load_generator(generator: torch.Generator | None, saved, device) -> Any:
    if generator is not None and saved is not None:
        generator.set_state(saved)
    return generator


def _pack_joint_limits(model: KinematicModel, where: str) -> dict:
    return {
        name: pack({"ref": joint.ref, "range": joint.range}, f"{where}.joint({name!r})")
        for name, joint in model.joints().items()
    }


def _load_joint_limits(model: KinematicModel, saved: dict, device) -> KinematicModel:
    joints = model.joints()
    for name, limits in saved.items():
        joints[name].ref = limits["ref"]
        joints[name].range = unpack(limits["range"], device)
    return model


def _load_value(current, saved, device) -> Any:
    return unpack(saved, device)


_PACKERS: dict[Saved, Callable[[Any, str], Any]] = {
    Saved.MODULE: _pack_module,
    Saved.VALUE: lambda value, where: pack(value, where),
    Saved.GENERATOR: _pack_generator,
    Saved.JOINT_LIMITS: _pack_joint_limits,
}
_LOADERS: dict[Saved, Callable[[Any, Any, torch.device], Any]] = {
    Saved.MODULE: _load_module,
    Saved.VALUE: _load_value,
    Saved.GENERATOR: _load_generator,
    Saved.JOINT_LIMITS: _load_joint_limits,
}


# --- values ------------------------------------------------------------------------------------


def pack(value, where: str):
    """``value`` as tensors, numbers, strings, lists, tuples and dicts (``weights_only``-safe).

    Arrays and kinid dataclasses (their fields) are tagged so that :func:`unpack` rebuilds them.

    Raises:
        TypeError: A value of another type (``where`` names it).
    """
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, torch.Tensor):
        return value.detach()
    if isinstance(value, np.ndarray):
        return {_NDARRAY: torch.from_numpy(np.array(value, copy=True))}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: pack(v, f"{where}[{k!r}]") for k, v in value.items()}
    if isinstance(value, list):
        return [pack(v, where) for v in value]
    if isinstance(value, tuple):
        return tuple(pack(v, where) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value)
        fields = {
            f.name: pack(getattr(value, f.name), f"{where}.{f.name}")
            for f in dataclasses.fields(value)
        }
        return {_DATACLASS: f"{cls.__module__}:{cls.__qualname__}", "fields": fields}
    raise TypeError(f"{where}: cannot checkpoint a {type(value).__name__}")


def unpack(value, device: torch.device):
    """The value :func:`pack` packed (tensors on ``device``).

    Raises:
        TypeError: A dataclass outside kinid (a checkpoint does not rebuild foreign classes).
    """
    if isinstance(value, torch.Tensor):
        return value.to(device)
    if isinstance(value, list):
        return [unpack(v, device) for v in value]
    if isinstance(value, tuple):
        return tuple(unpack(v, device) for v in value)
    if not isinstance(value, dict):
        return value
    if _NDARRAY in value:
        return value[_NDARRAY].numpy()
    if _DATACLASS in value:
        fields = {k: unpack(v, device) for k, v in value["fields"].items()}
        return _dataclass(value[_DATACLASS], fields)
    return {k: unpack(v, device) for k, v in value.items()}


def _dataclass(path: str, fields: dict):
    module, _, name = path.partition(":")
    if module.split(".")[0] not in _TRUSTED:
        raise TypeError(f"refusing to rebuild {path} from a checkpoint")
    cls = importlib.import_module(_MOVED_MODULES.get(module, module))
    for part in name.split("."):
        cls = getattr(cls, part)
    init = {f.name for f in dataclasses.fields(cls) if f.init}
    obj = cls(**{k: v for k, v in fields.items() if k in init})
    for key, item in fields.items():
        if key not in init:
            setattr(obj, key, item)
    return obj


# --- the process's random generators -------------------------------------------------------------


def rng_state() -> dict:
    """The states of torch's, CUDA's (when initialised), numpy's and Python's global generators."""
    numpy_state = np.random.get_state()
    state = {
        "torch": torch.get_rng_state(),
        "numpy": (
            numpy_state[0],
            torch.from_numpy(numpy_state[1].astype(np.int64)),
            *numpy_state[2:],
        ),
        "python": random.getstate(),
        "cuda": None,
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    """Restore the global generators from :func:`rng_state`."""
    torch.set_rng_state(state["torch"])
    name, keys, *rest = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), *rest))
    random.setstate(_as_tuples(state["python"]))
    if state["cuda"] is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _as_tuples(value):
    if isinstance(value, (list, tuple)):
        return tuple(_as_tuples(v) for v in value)
    return value
