"""kinid: identify kinematic models (joint axes and positions, tracker offsets) from motion data."""

from __future__ import annotations

from importlib import metadata as _metadata

from kinid.errors import DuplicateNameError as DuplicateNameError
from kinid.errors import ExportError as ExportError
from kinid.errors import KinidError as KinidError
from kinid.errors import ModelFileError as ModelFileError
from kinid.errors import ModelStructureError as ModelStructureError
from kinid.errors import PluginError as PluginError
from kinid.errors import UnknownNameError as UnknownNameError
from kinid.hookspecs import hookimpl as hookimpl
from kinid.joint import JointType as JointType
from kinid.joint import MjcfJoint as MjcfJoint
from kinid.joint import UrdfStep as UrdfStep
from kinid.loader import load_robot as load_robot
from kinid.loader import read_spec as read_spec
from kinid.model import KinematicModel as KinematicModel
from kinid.spec import FrameSpec as FrameSpec
from kinid.spec import JointSpec as JointSpec
from kinid.spec import MimicSpec as MimicSpec
from kinid.spec import ModelSpec as ModelSpec

try:
    __version__ = _metadata.version("kinid")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
