"""An identification run as a pipeline of stages.

:func:`identify` binds a model to a recording and runs :data:`DEFAULT_STAGES` in order, each a
:class:`kinid.identify.stages.base.Stage` that reads and updates one :class:`IdentifyRun`:

1. ``prepare``: trackers on the recorded bodies, the train/validation split, the encoder and the
   regularizer from their plugins, the geometry to learn.
2. ``initial guess``: the starting geometry (the model file's, or the functional start of
   :mod:`kinid.identify.start.functional_start`) and its errors, with the encoder fitted to it
   while the
   geometry is frozen.
3. ``autoencoder``: encoder and geometry trained together
   (:class:`kinid.identify.learning.training.Trainer`).
4. ``refine`` (``refine=True``, the default): Levenberg-Marquardt on geometry and angles
   (:mod:`kinid.identify.refinement.refine`) with robust weights, and the standard errors of the
   joints.
   ``explore`` (``explore=True``, the default): for tracked pairs with several hinges, the
   refinement restarted from the other functional starts, the lowest cost kept, optima that fit
   as well reported (:mod:`kinid.identify.start.explore`).
5. ``gauge``: the canonical gauge (:mod:`kinid.identify.gauges.canonical`: point, axis sense, angle
offset);
   the encoder follows it, and is refitted to the refined geometry.
6. ``report``: encoded angles of every frame, metrics, joint geometry in the measured frames,
   per-joint identifiability.

Further stages slot in by passing ``stages=``. Each stage is a module of
:mod:`kinid.identify.stages`. Exporting the result is :func:`kinid.runs.outputs.write_run`.

What a checkpoint (:mod:`kinid.runs.checkpoint`) keeps of a run is declared on
:class:`IdentifyRun` itself: a field whose ``metadata[CHECKPOINT]`` is a :class:`Saved` kind is
saved, and no other.
"""

from __future__ import annotations

import copy
import enum
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from kinid.atomic import WriteError
from kinid.errors import KinidError
from kinid.identify.chain import TrackedChain
from kinid.identify.config import IdentifyConfig
from kinid.identify.gauges.canonical import GaugeFix
from kinid.identify.learning.dataset import PoseDataset
from kinid.identify.learning.encoder import Encoder
from kinid.identify.learning.encoder_fit import AngleFit
from kinid.identify.learning.regularizer import Regularizer
from kinid.identify.learning.training import HistoryRow, TrainOutcome
from kinid.identify.refinement.refine import RefineOutcome
from kinid.identify.stages.autoencoder import AutoencoderStage
from kinid.identify.stages.base import Stage
from kinid.identify.stages.explore import ExploreStage
from kinid.identify.stages.gauge import GaugeStage
from kinid.identify.stages.initial_guess import InitialGuessStage
from kinid.identify.stages.prepare import PrepareStage
from kinid.identify.stages.refine import RefineStage
from kinid.identify.stages.report import ReportStage
from kinid.model.kinematic_model import KinematicModel
from kinid.recording.recording import Recording

if TYPE_CHECKING:
    from kinid.runs.checkpoint import Checkpointer

__all__ = [
    "CHECKPOINT",
    "DEFAULT_STAGES",
    "IdentifyConfig",
    "IdentifyRun",
    "Saved",
    "Stage",
    "identify",
]

CHECKPOINT = "checkpoint"
"""Key of a field's ``metadata`` that declares how a checkpoint saves it (a :class:`Saved`)."""


class Saved(enum.Enum):
    """How a checkpoint saves a field of :class:`IdentifyRun` (its ``metadata[CHECKPOINT]``)."""

    MODULE = "module"
    """A :class:`torch.nn.Module`: its ``state_dict()`` (parameters, buffers and what a module's
    ``get_extra_state`` returns) and its train/eval mode, loaded into the module ``prepare``
    rebuilds. State a plugin keeps in plain attributes is not saved."""
    VALUE = "value"
    """The value itself: tensors, arrays, numbers, strings, containers and kinid dataclasses of
    those; it replaces the field's value."""
    GENERATOR = "generator"
    """A :class:`torch.Generator`: its ``get_state()``."""
    JOINT_LIMITS = "joint limits"
    """A :class:`kinid.model.kinematic_model.KinematicModel`'s joint ``ref`` and ``range`` (plain
    attributes a stage may change: the gauge stage mirrors the range of a flipped axis); its
    parameters are saved with the chain that holds it."""


def _saved(kind: Saved, **kwargs: Any) -> Any:
    """A dataclass field that a checkpoint saves as ``kind``."""
    return field(metadata={CHECKPOINT: kind}, **kwargs)


@dataclass
class IdentifyRun:
    """The state the stages share; after :func:`identify` it is the result.

    Fields declared :class:`Saved` are what a checkpoint keeps; the others are given by the
    caller, rebuilt by ``prepare`` (deterministically) or are callbacks. A field added here
    that a later stage depends on must declare how it is saved.
    """

    model: KinematicModel = _saved(Saved.JOINT_LIMITS)
    """The model being identified (learned geometry after the run)."""
    recording: Recording
    """The recording (bodies named as in the model); read-only."""
    config: IdentifyConfig
    """The run's configuration."""
    chain: TrackedChain | None = _saved(Saved.MODULE, default=None)
    """The decoder, holding the model, its trackers and the registration (``prepare``)."""
    dataset: PoseDataset | None = None
    """The split data (``prepare``); read-only."""
    encoder: Encoder | None = _saved(Saved.MODULE, default=None)
    """The encoder (``prepare``)."""
    regularizer: Regularizer | None = _saved(Saved.MODULE, default=None)
    """The regularizer (``prepare``)."""
    geometry: list[torch.nn.Parameter] = field(default_factory=list)
    """Parameters being learned (``prepare``; their values are the chain's)."""
    outcome: TrainOutcome = _saved(Saved.VALUE, default_factory=TrainOutcome)
    """What the autoencoder stage did."""
    warmup: TrainOutcome = _saved(Saved.VALUE, default_factory=TrainOutcome)
    """What the encoder warm-up of the initial-guess stage did."""
    angles: np.ndarray | None = _saved(Saved.VALUE, default=None)
    """``(m, n_dof)`` encoded coordinates of every frame, NaN where not encodable (``report``)."""
    report: dict = _saved(Saved.VALUE, default_factory=dict)
    """The ``report.json`` content (``report``)."""
    start_metrics: dict = _saved(Saved.VALUE, default_factory=dict)
    """Errors of the starting geometry (``initial guess``)."""
    timing: dict[str, float] = _saved(Saved.VALUE, default_factory=dict)
    """Seconds per stage."""
    progress: Callable[[str, HistoryRow], None] | None = None
    """Called with ``(stage label, history row)`` during training."""
    generator: torch.Generator | None = _saved(Saved.GENERATOR, default=None)
    """The run's random generator (batch order; ``prepare``)."""
    initial: KinematicModel | None = None
    """A copy of the model as it was before the run."""
    initial_guess: dict = _saved(Saved.VALUE, default_factory=dict)
    """How the starting geometry was chosen (``method`` and its diagnostics)."""
    refinement: RefineOutcome | None = _saved(Saved.VALUE, default=None)
    """What the refine stage did, when it ran."""
    joint_std: dict | None = _saved(Saved.VALUE, default=None)
    """Standard errors of the reported joints, from the refinement."""
    gauge: GaugeFix | None = _saved(Saved.VALUE, default=None)
    """What the gauge stage changed."""
    refit: AngleFit | None = _saved(Saved.VALUE, default=None)
    """What the gauge stage's refit of the encoder to the refined coordinates did, if it ran."""
    start_state: dict | None = _saved(Saved.VALUE, default=None)
    """The chain's state before the initial guess (file geometry, trackers at their first
    offsets): where the exploration's restarts begin."""
    exploration: dict | None = _saved(Saved.VALUE, default=None)
    """What the explore stage found (:func:`kinid.identify.start.explore.explore`), if it ran."""
    refine_progress: Callable[[int, float], None] | None = None
    """Called with ``(iteration, cost)`` during the refinement."""
    checkpoint: Checkpointer | None = None
    """Where the run saves its state to be resumed (:mod:`kinid.runs.checkpoint`), or None."""


DEFAULT_STAGES: tuple[Stage, ...] = (
    PrepareStage(),
    InitialGuessStage(),
    AutoencoderStage(),
    RefineStage(),
    ExploreStage(),
    GaugeStage(),
    ReportStage(),
)
"""The pipeline of :func:`identify`."""


def identify(
    model: KinematicModel,
    recording: Recording,
    config: IdentifyConfig | None = None,
    *,
    stages: Sequence[Stage] = DEFAULT_STAGES,
    progress: Callable[[str, HistoryRow], None] | None = None,
    checkpoint: Checkpointer | None = None,
    refine_progress: Callable[[int, float], None] | None = None,
    stage_progress: Callable[[str], None] | None = None,
) -> IdentifyRun:
    """Identify ``model``'s geometry from ``recording``.

    With ``checkpoint``, the run's state is saved after every stage and inside the autoencoder
    stage (:mod:`kinid.runs.checkpoint`); a ``KeyboardInterrupt`` then propagates, leaving the last
    checkpoint to resume from. A checkpointer opened on an interrupted run
    (:meth:`~kinid.runs.checkpoint.Checkpointer.open`) resumes it: the completed stages are skipped
    (``prepare`` and any stage with ``rerun_on_resume = True`` run again to rebuild the run's
    structure), the saved state is loaded, and the run continues where it stopped, ending as
    an uninterrupted run would.

    Args:
        model: The starting model; its parameters are updated in place (trackers are added).
            When resuming, the model as loaded from its file, not one a run already used.
        recording: Measured poses; body names must be model body/link names.
        config: Run configuration (defaults when None); when resuming, the run's own.
        stages: The pipeline (:data:`DEFAULT_STAGES`).
        progress: Called with ``(stage label, history row)`` at each evaluation.
        checkpoint: Saves the run's state into its output directory, or resumes it.
        refine_progress: Called with ``(iteration, cost)`` after each refinement step.
        stage_progress: Called with a stage's name when it starts.

    Returns:
        The finished run: learned model, angles, report.

    Raises:
        KinidError: Bad configuration (``ConfigError``), unknown plugin or body names
            (``UnknownNameError``), unusable data (``DataError``), a checkpoint of another
            configuration (``CheckpointError``). A directory the checkpointer created for this
            run is removed again when such an error ends it.
    """
    config = (config or IdentifyConfig()).resolved()
    config.validate()
    run = IdentifyRun(
        model=model,
        recording=recording,
        config=config,
        progress=progress,
        checkpoint=checkpoint,
        refine_progress=refine_progress,
    )
    run.initial = copy.deepcopy(model)
    start = time.perf_counter()
    done: set[str] = set()
    restored = True
    if checkpoint is not None:
        done = checkpoint.begin(run, [stage.name for stage in stages])
        restored = not checkpoint.resuming
    try:
        for stage in stages:
            if stage.name in done:
                if stage.rerun_on_resume:
                    stage.run(run)
                continue
            if not restored:
                checkpoint.restore(run)
                restored = True
            if stage_progress is not None:
                stage_progress(stage.name)
            began = time.perf_counter()
            stage.run(run)
            run.timing[stage.name] = time.perf_counter() - began
            if checkpoint is not None:
                checkpoint.stage_done(run, stage.name)
        if not restored:
            checkpoint.restore(run)
    except KinidError as exc:
        # bad input: nothing worth resuming; a failed write (a full disk) keeps the checkpoint
        if checkpoint is not None and not isinstance(exc, WriteError):
            checkpoint.discard()
        raise
    earlier = sum(v for k, v in run.timing.items() if k in done and k != "total")
    run.timing["total"] = earlier + time.perf_counter() - start
    if run.report:
        run.report["timing"] = {k: round(v, 4) for k, v in run.timing.items()}
    return run
