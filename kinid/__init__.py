"""kinid: identify kinematic models (joint axes and positions, tracker offsets) from motion data."""

from __future__ import annotations

from kinid.threads import passive_openmp

passive_openmp()  # before the first import of torch (OpenMP reads it when it loads)

import os as _os  # noqa: E402
import sys as _sys  # noqa: E402

try:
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
    from kinid.recording.format import RecordingFormat as RecordingFormat
    from kinid.recording.io import read_recording as read_recording
    from kinid.recording.io import write_recording as write_recording
    from kinid.recording.recording import Recording as Recording
    from kinid.tools.simulate import simulate as simulate
    from kinid.version import __version__ as __version__
except KeyboardInterrupt:
    # Ctrl-C while torch loads (a second or two): the command line exits quietly with 130, as it
    # does when interrupted later; a program importing kinid gets its KeyboardInterrupt
    _program = _os.path.basename(_sys.argv[0] if _sys.argv else "")
    if _program in ("kinid", "kinid.exe", "__main__.py"):
        _sys.stderr.write("kinid: interrupted\n")
        raise SystemExit(130) from None
    raise
