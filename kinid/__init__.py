"""kinid: identify kinematic models (joint axes and positions, tracker offsets) from motion data."""

from __future__ import annotations

from importlib import metadata as _metadata

from kinid.encoder import Encoder as Encoder
from kinid.encoder import EncoderContext as EncoderContext
from kinid.encoder import Latent as Latent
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
from kinid.identify import IdentifyConfig as IdentifyConfig
from kinid.identify import identify as identify
from kinid.io.recording_io import read_recording as read_recording
from kinid.io.recording_io import write_recording as write_recording
from kinid.joint import JointType as JointType
from kinid.joint import MjcfJoint as MjcfJoint
from kinid.joint import UrdfStep as UrdfStep
from kinid.loader import load_robot as load_robot
from kinid.loader import read_spec as read_spec
from kinid.model import KinematicModel as KinematicModel
from kinid.recording import Recording as Recording
from kinid.regularizer import Regularizer as Regularizer
from kinid.simulate import simulate as simulate
from kinid.spec import FrameSpec as FrameSpec
from kinid.spec import JointSpec as JointSpec
from kinid.spec import MimicSpec as MimicSpec
from kinid.spec import ModelSpec as ModelSpec
from kinid.training import TrainSettings as TrainSettings

try:
    __version__ = _metadata.version("kinid")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
