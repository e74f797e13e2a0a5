"""kinid: identify kinematic models (joint axes and positions, tracker offsets) from motion data.

The public names (``kinid.KinematicModel``, ``kinid.identify``, ``kinid.hookimpl``...) are
imported on first use (PEP 562), so ``import kinid`` and the commands that need no tensors
(``kinid --version``, ``kinid plugins``, ``kinid data``...) do not load torch. Every name in
:data:`__all__` is importable as ``from kinid import X``.
"""

from __future__ import annotations

import importlib as _importlib
import importlib.util as _importlib_util
import sys as _sys
import types as _types
from typing import TYPE_CHECKING as _TYPE_CHECKING
from typing import Any as _Any

from kinid.threads import passive_openmp

passive_openmp()  # before the first import of torch (OpenMP reads it when it loads)

if _TYPE_CHECKING:
    from kinid.errors import ConfigError as ConfigError
    from kinid.errors import DataError as DataError
    from kinid.errors import DuplicateNameError as DuplicateNameError
    from kinid.errors import ExportError as ExportError
    from kinid.errors import KinidError as KinidError
    from kinid.errors import ModelFileError as ModelFileError
    from kinid.errors import ModelStructureError as ModelStructureError
    from kinid.errors import PluginError as PluginError
    from kinid.errors import UnknownNameError as UnknownNameError
    from kinid.hookspecs import hookimpl as hookimpl
    from kinid.identify.config import IdentifyConfig as IdentifyConfig
    from kinid.identify.learning.encoder import Encoder as Encoder
    from kinid.identify.learning.encoder import EncoderContext as EncoderContext
    from kinid.identify.learning.encoder import Latent as Latent
    from kinid.identify.learning.regularizer import Regularizer as Regularizer
    from kinid.identify.learning.regularizer import RegularizerContext as RegularizerContext
    from kinid.identify.learning.training import TrainSettings as TrainSettings
    from kinid.identify.model_view import JointView as JointView
    from kinid.identify.model_view import ModelView as ModelView
    from kinid.identify.run import identify as identify
    from kinid.model.formats.base import ModelFormat as ModelFormat
    from kinid.model.joint_element import JointElement as JointElement
    from kinid.model.joint_type import JointLine as JointLine
    from kinid.model.joint_type import JointType as JointType
    from kinid.model.joint_type import MjcfJoint as MjcfJoint
    from kinid.model.joint_type import UrdfStep as UrdfStep
    from kinid.model.kinematic_model import KinematicModel as KinematicModel
    from kinid.model.load import load_robot as load_robot
    from kinid.model.load import read_spec as read_spec
    from kinid.model.load import write_model as write_model
    from kinid.model.pk_import import from_pk_chain as from_pk_chain
    from kinid.model.pk_interop import pk_joint_values as pk_joint_values
    from kinid.model.spec import FrameSpec as FrameSpec
    from kinid.model.spec import JointSpec as JointSpec
    from kinid.model.spec import MimicSpec as MimicSpec
    from kinid.model.spec import ModelSpec as ModelSpec
    from kinid.plugins.lazy import LazyClass as LazyClass
    from kinid.recording.format import RecordingFormat as RecordingFormat
    from kinid.recording.io import read_recording as read_recording
    from kinid.recording.io import write_recording as write_recording
    from kinid.recording.recording import Recording as Recording
    from kinid.tools.simulate import simulate as simulate
    from kinid.version import __version__ as __version__

__all__ = [
    "ConfigError",
    "DataError",
    "DuplicateNameError",
    "ExportError",
    "KinidError",
    "ModelFileError",
    "ModelStructureError",
    "PluginError",
    "UnknownNameError",
    "hookimpl",
    "IdentifyConfig",
    "Encoder",
    "EncoderContext",
    "Latent",
    "Regularizer",
    "RegularizerContext",
    "TrainSettings",
    "JointView",
    "ModelView",
    "identify",
    "ModelFormat",
    "JointElement",
    "JointLine",
    "JointType",
    "MjcfJoint",
    "UrdfStep",
    "KinematicModel",
    "load_robot",
    "read_spec",
    "write_model",
    "from_pk_chain",
    "pk_joint_values",
    "FrameSpec",
    "JointSpec",
    "MimicSpec",
    "ModelSpec",
    "LazyClass",
    "RecordingFormat",
    "read_recording",
    "write_recording",
    "Recording",
    "simulate",
    "__version__",
]

_SOURCES: dict[str, str] = {
    "ConfigError": "kinid.errors",
    "DataError": "kinid.errors",
    "DuplicateNameError": "kinid.errors",
    "ExportError": "kinid.errors",
    "KinidError": "kinid.errors",
    "ModelFileError": "kinid.errors",
    "ModelStructureError": "kinid.errors",
    "PluginError": "kinid.errors",
    "UnknownNameError": "kinid.errors",
    "hookimpl": "kinid.hookspecs",
    "IdentifyConfig": "kinid.identify.config",
    "Encoder": "kinid.identify.learning.encoder",
    "EncoderContext": "kinid.identify.learning.encoder",
    "Latent": "kinid.identify.learning.encoder",
    "Regularizer": "kinid.identify.learning.regularizer",
    "RegularizerContext": "kinid.identify.learning.regularizer",
    "TrainSettings": "kinid.identify.learning.training",
    "JointView": "kinid.identify.model_view",
    "ModelView": "kinid.identify.model_view",
    "identify": "kinid.identify.run",
    "ModelFormat": "kinid.model.formats.base",
    "JointElement": "kinid.model.joint_element",
    "JointLine": "kinid.model.joint_type",
    "JointType": "kinid.model.joint_type",
    "MjcfJoint": "kinid.model.joint_type",
    "UrdfStep": "kinid.model.joint_type",
    "KinematicModel": "kinid.model.kinematic_model",
    "load_robot": "kinid.model.load",
    "read_spec": "kinid.model.load",
    "write_model": "kinid.model.load",
    "from_pk_chain": "kinid.model.pk_import",
    "pk_joint_values": "kinid.model.pk_interop",
    "FrameSpec": "kinid.model.spec",
    "JointSpec": "kinid.model.spec",
    "MimicSpec": "kinid.model.spec",
    "ModelSpec": "kinid.model.spec",
    "LazyClass": "kinid.plugins.lazy",
    "RecordingFormat": "kinid.recording.format",
    "read_recording": "kinid.recording.io",
    "write_recording": "kinid.recording.io",
    "Recording": "kinid.recording.recording",
    "simulate": "kinid.tools.simulate",
    "__version__": "kinid.version",
}
"""Public name → the module that defines it (imported when the name is first used)."""


def __getattr__(name: str) -> _Any:
    """Import a public name's module on first use and keep the name (PEP 562).

    A subpackage or module of kinid not imported yet (``kinid.geometry``) is imported too.
    """
    source = _SOURCES.get(name)
    if source is None:
        if not name.startswith("_") and _importlib_util.find_spec(f"kinid.{name}") is not None:
            return _importlib.import_module(f"kinid.{name}")  # sets the attribute itself
        raise AttributeError(f"module 'kinid' has no attribute {name!r}")
    value = getattr(_importlib.import_module(source), name)
    if name != "identify":  # kept by _Package: the subpackage kinid.identify must not shadow it
        globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names with the public ones not imported yet."""
    return sorted(set(globals()) | set(__all__))


class _Package(_types.ModuleType):
    """kinid's module type: ``kinid.identify`` stays the function when the subpackage loads.

    Importing the subpackage ``kinid.identify`` (``from kinid.identify.run import ...``) sets the
    attribute ``identify`` of its parent to the subpackage; here that assignment is kept aside
    (``sys.modules["kinid.identify"]`` holds the subpackage) and the attribute is the function.
    """

    @property
    def identify(self) -> _Any:
        """:func:`kinid.identify.run.identify` (imported on first use), unless rebound."""
        bound = self.__dict__.get("_identify")
        if bound is not None:
            return bound
        return _importlib.import_module("kinid.identify.run").identify

    @identify.setter
    def identify(self, value: _Any) -> None:
        if not isinstance(value, _types.ModuleType):  # a user's own binding (a test's patch)
            self.__dict__["_identify"] = value


_sys.modules[__name__].__class__ = _Package
