"""An identification run as a pipeline of stages.

:func:`identify` binds a model to a recording and runs :data:`DEFAULT_STAGES` in order, each a
:class:`Stage` that reads and updates one :class:`IdentifyRun`:

1. ``prepare``: trackers on the recorded bodies, the train/validation split, the encoder and the
   regularizer from their plugins, the geometry to learn.
2. ``initial guess``: the starting geometry (the model file's) and its errors, with the
   encoder fitted to it while the geometry is frozen.
3. ``autoencoder``: encoder and geometry trained together (:class:`kinid.identify.training.Trainer`).
4. ``refine`` (``refine=True``, the default): Levenberg-Marquardt on geometry and angles
   (:mod:`kinid.identify.refine`) with robust weights, and the standard errors of the joints.
5. ``gauge``: the canonical gauge (:mod:`kinid.identify.gauge`: point, axis sense, angle offset); the
   encoder follows it, and is refitted to the refined geometry.
6. ``report``: encoded angles of every frame, metrics, joint geometry in the measured frames,
   per-joint identifiability.

Further stages slot in by passing ``stages=``.
Exporting the result is :func:`kinid.runs.outputs.write_run`.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np
import torch

from kinid.errors import ConfigError
from kinid.identify.chain import REGISTRATION, TrackedChain
from kinid.identify.dataset import PoseDataset
from kinid.identify.encoder import Encoder, EncoderContext
from kinid.identify.joint_geometry import joint_geometry
from kinid.identify.metrics import pose_errors, reported_errors
from kinid.identify.regularizer import Regularizer
from kinid.identify.training import HistoryRow, Trainer, TrainOutcome, TrainSettings, encode_frames
from kinid.model.kinematic_model import BODY_TRANSFORMS, KinematicModel
from kinid.recording.recording import Recording
from kinid.version import versions

if TYPE_CHECKING:
    from kinid.runs.checkpoint import Checkpointer

__all__ = [
    "IdentifyConfig",
    "IdentifyRun",
    "Stage",
    "identify",
    "DEFAULT_STAGES",
    "TRAINING_LOSS",
]

INIT_METHODS = ("auto", "file", "functional")
REJECT_OUTLIERS = 10.0
"""Residual norm, in medians, above which the refinement leaves a (frame, body) pair out."""
REFINED_EPOCHS = 60
"""Default autoencoder epochs when the refinement follows."""
"""Values of :attr:`IdentifyConfig.init`."""

TRAINING_LOSS = (
    "mean over measured (frame, body) pairs of |Δp|²/pos_scale² + ‖ΔR‖²_F/(2·rot_scale²)"
)
"""What the ``ae`` and ``ica`` reconstruction loss is, as written in report.json."""


@dataclass
class IdentifyConfig:
    """Everything that configures a run (written to ``report.json`` as ``config``).

    Attributes:
        reg: Regularizer plugin name (``ae``, ``ica``, ``vae`` or a third party's).
        encoder: Encoder plugin name (``mlp``, ``direct`` or a third party's).
        reg_weight: Regularizer weight; the plugin's default when None.
        encoder_options: Encoder options (``KEY=VALUE`` strings from the CLI).
        reg_options: Regularizer options.
        val_fraction: Share of frames (the last ones in time) held out for validation.
        seed: Seed of every random choice (weights, batch order, VAE samples).
        device: ``cpu`` or ``cuda`` (``cuda:N``).
        learn: Parameter groups to learn; None means every group except ``body_transforms``
            (which the joint lines and tracker offsets make redundant).
        init: Starting geometry: ``file`` (the model file's, trackers at the body frames),
            ``functional`` (:func:`functional_start`: hinges between tracked bodies on the
            data's functional axes and pivots, tracker offsets from a reference frame; needs a
            tracked root segment), or ``auto`` (``functional`` when the root segment is
            tracked, else ``file``).
        refine: Refine geometry and the training frames' angles by Levenberg-Marquardt after
            the autoencoder (:mod:`kinid.identify.refine`), then fit the encoder to the result.
        refine_frames: Most training frames (evenly spaced) the refinement uses.
        robust: Robust refinement: Huber weights, and (frame, body) pairs whose residual is over
            :data:`REJECT_OUTLIERS` medians left out as outliers; False is plain least squares.
        refine_iterations: Most Levenberg-Marquardt iterations (it stops on convergence).
        warmup_epochs: Epochs fitting only the encoder to the starting geometry (and to the
            refined one).
        train: Settings of the autoencoder stage.
    """

    reg: str = "ae"
    encoder: str = "mlp"
    reg_weight: float | None = None
    encoder_options: dict[str, str] = field(default_factory=dict)
    reg_options: dict[str, str] = field(default_factory=dict)
    val_fraction: float = 0.1
    seed: int = 0
    device: str = "cpu"
    learn: tuple[str, ...] | None = None
    init: str = "auto"
    refine: bool = True
    refine_frames: int = 5000
    robust: bool = True
    refine_iterations: int = 100
    warmup_epochs: int = 20
    train: TrainSettings = field(default_factory=TrainSettings)

    def validate(self) -> None:
        """Check the values.

        Raises:
            ConfigError: A value out of range, or a device that does not exist.
        """
        t = self.train
        checks = [
            (0.0 <= self.val_fraction < 1.0, "--val-fraction must be in [0, 1)"),
            (t.epochs is None or t.epochs >= 0, "--epochs must be >= 0"),
            (self.warmup_epochs >= 0, "warm-up epochs must be >= 0"),
            (self.refine_frames >= 1, "--refine-frames must be >= 1"),
            (self.refine_iterations >= 1, "--refine-iterations must be >= 1"),
            (self.init in INIT_METHODS, f"--init must be one of {', '.join(INIT_METHODS)}"),
            (t.batch_size > 0, "--batch-size must be > 0"),
            (t.lr > 0 and math.isfinite(t.lr), "--lr must be a positive number"),
            (t.geometry_lr > 0 and math.isfinite(t.geometry_lr), "--geometry-lr must be > 0"),
            (t.time_budget is None or t.time_budget > 0, "--time-budget must be > 0 seconds"),
            (t.pos_scale > 0 and t.rot_scale > 0, "loss scales must be > 0"),
            (
                self.reg_weight is None
                or (self.reg_weight >= 0 and math.isfinite(self.reg_weight)),
                "--reg-weight must be a number >= 0",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)
        if self.device.startswith("cuda"):
            if not torch.cuda.is_available():
                raise ConfigError(f"--device {self.device}: no CUDA device is available here")
        elif self.device != "cpu":
            raise ConfigError(f"--device {self.device!r}: use cpu or cuda (cuda:N)")

    def resolved(self) -> IdentifyConfig:
        """A copy with the defaults that depend on other settings filled in.

        The autoencoder's epochs default to :data:`REFINED_EPOCHS` when the refinement follows
        (it only has to bring the geometry into the refinement's reach and give the encoder a
        start) and to :data:`kinid.identify.training.DEFAULT_EPOCHS` otherwise.
        """
        from kinid.identify.training import DEFAULT_EPOCHS

        if self.train.epochs is not None:
            return self
        epochs = REFINED_EPOCHS if self.refine else DEFAULT_EPOCHS
        return replace(self, train=replace(self.train, epochs=epochs))

    def as_dict(self) -> dict:
        """JSON-ready copy."""
        out = asdict(self)
        out["learn"] = None if self.learn is None else list(self.learn)
        return out


@dataclass
class IdentifyRun:
    """The state the stages share; after :func:`identify` it is the result.

    Attributes:
        model: The model being identified (learned geometry after the run).
        recording: The recording (bodies named as in the model).
        config: The run's configuration.
        chain: The decoder (set by ``prepare``).
        dataset: The split data (``prepare``).
        encoder: The encoder (``prepare``).
        regularizer: The regularizer (``prepare``).
        geometry: Parameters being learned (``prepare``).
        outcome: What the autoencoder stage did.
        warmup: What the encoder warm-up of the initial-guess stage did.
        angles: ``(m, n_dof)`` encoded coordinates of every frame, NaN where not encodable.
        report: The ``report.json`` content (``report``).
        start_metrics: Errors of the starting geometry (``initial guess``).
        timing: Seconds per stage.
        progress: Called with ``(stage label, history row)`` during training.
        generator: The run's random generator (batch order).
        initial: A copy of the model as it was before the run.
        initial_guess: How the starting geometry was chosen (``method`` and its diagnostics).
        refinement: The :class:`kinid.identify.refine.RefineOutcome`, when the refine stage ran.
        joint_std: Standard errors of the reported joints, from the refinement.
        gauge: The :class:`kinid.identify.gauge.GaugeFix` of the gauge stage.
        refine_progress: Called with ``(iteration, cost)`` during the refinement.
        checkpoint: Where the run saves its state to be resumed (:mod:`kinid.runs.checkpoint`), or
            None. Every field above from ``outcome`` on (except callbacks, ``generator`` and
            ``initial``) is saved in a checkpoint, so a field added here must hold tensors,
            arrays, numbers, strings, containers or dataclasses of those.
    """

    model: KinematicModel
    recording: Recording
    config: IdentifyConfig
    chain: TrackedChain | None = None
    dataset: PoseDataset | None = None
    encoder: Encoder | None = None
    regularizer: Regularizer | None = None
    geometry: list[torch.nn.Parameter] = field(default_factory=list)
    outcome: TrainOutcome = field(default_factory=TrainOutcome)
    warmup: TrainOutcome = field(default_factory=TrainOutcome)
    angles: np.ndarray | None = None
    report: dict = field(default_factory=dict)
    start_metrics: dict = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    progress: Callable[[str, HistoryRow], None] | None = None
    generator: torch.Generator | None = None
    initial: KinematicModel | None = None
    initial_guess: dict = field(default_factory=dict)
    refinement: object | None = None
    joint_std: dict | None = None
    gauge: object | None = None
    refine_progress: Callable[[int, float], None] | None = None
    checkpoint: Checkpointer | None = None


class Stage(Protocol):
    """One step of an identification run."""

    name: str

    def run(self, run: IdentifyRun) -> None:
        """Update ``run`` in place."""


class PrepareStage:
    """Bind the model to the data and build the plugins."""

    name = "prepare"

    def run(self, run: IdentifyRun) -> None:
        from kinid.plugins.manager import encoders, regularizers

        config = run.config
        reg_cls = regularizers().get(config.reg, context="--reg")
        enc_cls = encoders().get(config.encoder, context="--encoder")
        if reg_cls.variational and not enc_cls.supports_variational:
            raise ConfigError(
                f"--reg {config.reg} needs a variational encoder; --encoder {config.encoder} "
                "cannot output a variance"
            )
        torch.manual_seed(config.seed)
        run.generator = torch.Generator().manual_seed(config.seed)
        device = torch.device(config.device)
        run.chain = TrackedChain(run.model, run.recording.bodies)
        run.dataset = PoseDataset(run.recording, run.chain, config.val_fraction)
        _check_units(run)
        run.chain.to(device)
        learn = config.learn
        if learn is None:
            groups = [g for g in run.model.parameter_groups() if g != BODY_TRANSFORMS]
            learn = (*groups, REGISTRATION)
        run.geometry = run.chain.geometry_parameters(learn)
        context = EncoderContext(
            joint_names=list(run.model.joint_names),
            q_center=run.model.qpos0(),
            q_range=run.model.joint_ranges(),
            n_bodies=run.dataset.n_bodies,
            anchored=run.chain.anchor is not None,
            n_train=len(run.dataset.train_frames),
            train=run.dataset.batch(run.dataset.train_frames),
            variational=reg_cls.variational,
            tracked_parents=run.chain.tracked_parents(),
            dof_bodies=run.chain.dof_bodies(),
        )
        run.encoder = enc_cls(context, **config.encoder_options).to(device)
        run.regularizer = reg_cls(config.reg_weight, **config.reg_options).to(device)


class InitialGuessStage:
    """The starting geometry (:func:`functional_start`); the encoder fitted to it, frozen."""

    name = "initial guess"

    def run(self, run: IdentifyRun) -> None:
        config = run.config
        run.initial_guess = functional_start(run)
        device = run.model.frame_transforms[0].pos.device
        # the encoder starts at the angles the functional start gave its reference frames
        offset = torch.zeros(run.model.n_dof, dtype=torch.float64)
        for pair in run.initial_guess.get("pairs", {}).values():
            if "reference_angle_deg" in pair:
                column = run.model.joint_columns(pair["joint"])[0]
                offset[column] = math.radians(pair["reference_angle_deg"]) - float(
                    run.model.qpos0()[column]
                )
        if bool(offset.any()):
            dtype = run.model.frame_transforms[0].pos.dtype
            run.encoder.reparametrize(
                torch.ones_like(offset).to(device, dtype), offset.to(device, dtype)
            )
        train = run.dataset.batch(run.dataset.train_frames, device)
        if not run.encoder.warm_start(run.chain, train) and config.warmup_epochs:
            run.warmup = _fit_encoder(run, "warm-up", final_lr_fraction=1.0)
        run.start_metrics = _metrics(run)


class AutoencoderStage:
    """Train encoder and geometry together (resumable at an epoch from a checkpoint)."""

    name = "autoencoder"

    def run(self, run: IdentifyRun) -> None:
        trainer = Trainer(
            run.chain,
            run.encoder,
            run.regularizer,
            run.dataset,
            run.geometry,
            run.config.train,
            run.generator,
        )
        hook = resume = None
        if run.checkpoint is not None:
            hook = run.checkpoint.training_hook(run, self.name)
            resume = run.checkpoint.stage_state(self.name)
        run.outcome = trainer.run(
            _forward(run, "autoencoder"),
            checkpoint=hook,
            resume=resume,
            stop_on_interrupt=run.checkpoint is None,
        )


class RefineStage:
    """Levenberg-Marquardt on geometry and the training frames' angles (:mod:`kinid.identify.refine`).

    At most :attr:`IdentifyConfig.refine_frames` training frames (evenly spaced in time) take
    part; the standard errors of the reported joints are computed at the optimum.
    """

    name = "refine"

    def run(self, run: IdentifyRun) -> None:
        from kinid.identify.refine import RefineSettings, refine
        from kinid.identify.uncertainty import joint_std

        if not run.config.refine or not run.geometry:
            return
        dataset, chain, train = run.dataset, run.chain, run.config.train
        device = run.model.frame_transforms[0].pos.device
        frames = dataset.train_frames
        if len(frames) > run.config.refine_frames:
            pick = np.linspace(0, len(frames) - 1, run.config.refine_frames).round().astype(int)
            frames = frames[np.unique(pick)]
        batch = dataset.batch(frames, device)
        start, _ = encode_frames(run.encoder, chain, dataset, frames)
        settings = RefineSettings(
            huber=RefineSettings.huber if run.config.robust else 0.0,
            reject=REJECT_OUTLIERS if run.config.robust else 0.0,
            pos_scale=train.pos_scale,
            rot_scale=train.rot_scale,
            max_iterations=run.config.refine_iterations,
            progress=run.refine_progress,
        )
        _, run.refinement = refine(chain, run.geometry, batch, start, settings)
        run.refinement.frames = frames
        tracked = dict(zip(chain.bodies, chain.trackers, strict=True))
        world_from_model = _world_from_model(chain)
        run.joint_std = joint_std(
            run.model,
            run.geometry,
            run.refinement.covariance,
            tracked,
            world_from_model,
            null_space=run.refinement.null_space,
        )


class GaugeStage:
    """Canonical gauges (:mod:`kinid.identify.gauge`); the encoder follows, refitted after a refinement."""

    name = "gauge"

    def run(self, run: IdentifyRun) -> None:
        from kinid.identify.gauge import canonicalize

        fix = canonicalize(run.model, run.initial, run.chain)
        run.gauge = fix
        exact = True
        if fix.changes_angles:
            dtype = run.model.frame_transforms[0].pos.dtype
            device = run.model.frame_transforms[0].pos.device
            scale = torch.as_tensor(fix.scale, dtype=dtype, device=device)
            offset = torch.as_tensor(fix.offset, dtype=dtype, device=device)
            exact = run.encoder.reparametrize(scale, offset)
        if run.refinement is None and exact:
            return
        device = run.model.frame_transforms[0].pos.device
        batch = run.dataset.batch(run.dataset.train_frames, device)
        if not run.encoder.warm_start(run.chain, batch) and run.config.warmup_epochs:
            _fit_encoder(run, "encoder refit", final_lr_fraction=0.1)


def _refinement_report(run: IdentifyRun) -> dict | None:
    """``report.json``'s ``refinement``: what the Levenberg-Marquardt stage did."""
    outcome = run.refinement
    if outcome is None:
        return None
    out = {
        "iterations": outcome.iterations,
        "converged": outcome.converged,
        "cost_start": outcome.cost_start,
        "cost_end": outcome.cost_end,
        "frames": int(len(outcome.frames)),
        "downweighted_pairs": outcome.downweighted,
    }
    if outcome.weights is not None:
        weights = outcome.weights.detach().cpu().numpy()
        measured = run.dataset.mask[torch.as_tensor(outcome.frames)].cpu().numpy()
        if run.dataset.anchor is not None:
            measured[:, run.dataset.anchor] = False
        low = (weights <= 0.0) & measured
        bodies = run.dataset.bodies
        out["outlier_frames"] = {
            "rule": f"left out: residual norm over {REJECT_OUTLIERS:g}x the median of all "
            "(frame, body) pairs",
            "count": int(low.any(axis=1).sum()),
            "per_body": {bodies[b]: int(low[:, b].sum()) for b in range(len(bodies))},
            "frames": [int(f) for f in np.asarray(outcome.frames)[low.any(axis=1)][:200]],
        }
    return out


def _world_from_model(chain: TrackedChain) -> np.ndarray | None:
    registration = chain.world_from_model()
    if registration is None:
        return None
    out = np.eye(4)
    out[:3] = registration.detach().cpu().double().numpy()
    return out


class ReportStage:
    """Angles of every frame, metrics and the joint geometry in the measured frames."""

    name = "report"

    def run(self, run: IdentifyRun) -> None:
        dataset, chain = run.dataset, run.chain
        usable = np.flatnonzero(dataset.usable)
        q, _ = encode_frames(run.encoder, chain, dataset, usable)
        angles = np.full((run.recording.n_frames, run.model.n_dof), np.nan)
        angles[usable] = q.cpu().double().numpy()
        run.angles = angles
        metrics = _metrics(run)
        world_from_model = _world_from_model(chain)
        tracked = dict(zip(chain.bodies, chain.trackers, strict=True))
        offsets = {}
        for body, tracker in tracked.items():
            transform = run.model.frame_transforms[run.model.frame_names.index(tracker)]
            pos, quat = transform.numpy()
            offsets[body] = {"pos": pos.tolist(), "quat": quat.tolist()}
        rec = run.recording
        joints = joint_geometry(run.model, tracked, world_from_model)
        _diagnose(run, joints)
        for name, std in (run.joint_std or {}).items():
            if name in joints:
                joints[name]["std"] = std
                joints[name]["identifiability"] = _identifiability(std, joints[name])
        run.report = {
            "joints": joints,
            "metrics": {
                **metrics["summary"],
                **_ik_metrics(run),
                "per_body": metrics["per_body"],
            },
            "start_metrics": run.start_metrics.get("summary", {}),
            "initial_guess": run.initial_guess,
            "refinement": _refinement_report(run),
            "gauge": None if run.gauge is None else run.gauge.as_dict(),
            "training_loss": TRAINING_LOSS
            if not run.regularizer.variational
            else "Gaussian NLL of the scaled residual (learnable std) + weight·KL",
            "loss_scales": {
                "pos_scale_m": run.config.train.pos_scale,
                "rot_scale_rad": run.config.train.rot_scale,
            },
            "metric_definitions": {
                "mse": "mean squared error over all 16 entries of the 4x4 pose matrices of every "
                "measured (frame, tracked body) pair, metres (the reference paper's Table I)",
                "pos_rmse_mm": "RMS position error of the tracked bodies (anchor excluded), mm",
                "val_ik_*": "the same on the validation frames with each frame's angles solved by "
                "inverse kinematics instead of encoded: the identified model's own fit",
                "rot_rmse_deg": "RMS rotation angle error of the tracked bodies (anchor "
                "excluded), degrees",
            },
            "data": {
                "source": rec.source,
                "frames": rec.n_frames,
                "bodies": rec.bodies,
                "rate_hz": rec.rate(),
                "missing_fraction": rec.missing_fraction(),
                "anchor": chain.anchor_name,
                "train_frames": int(len(dataset.train_frames)),
                "val_frames": int(len(dataset.val_frames)),
                "unusable_frames": int((~dataset.usable).sum()),
            },
            "model": {
                "name": run.model.name,
                "source": run.model.source,
                "dof": run.model.n_dof,
                "joint_names": list(run.model.joint_names),
            },
            "tracker_offsets": offsets,
            "registration": None if world_from_model is None else world_from_model.tolist(),
            "training": {
                "epochs": len(run.outcome.history) and run.outcome.history[-1].epoch,
                "best_epoch": run.outcome.best_epoch,
                "stop_reason": run.outcome.stop_reason,
                "nonfinite_backoffs": run.outcome.backoffs,
                "warmup_epochs": len(run.warmup.history) and run.warmup.history[-1].epoch,
            },
            "regularizer": {"name": run.config.reg, "weight": run.regularizer.weight},
            "encoder": {"name": run.config.encoder, "options": _encoder_options(run.encoder)},
            "config": run.config.as_dict(),
            "versions": versions(),
            "timing": {},
        }


DEFAULT_STAGES: tuple[Stage, ...] = (
    PrepareStage(),
    InitialGuessStage(),
    AutoencoderStage(),
    RefineStage(),
    GaugeStage(),
    ReportStage(),
)


UNIT_MISMATCH_RATIO = 100.0
"""Data-to-model size ratio beyond which the recording's length unit is taken to be wrong."""


def _check_units(run: IdentifyRun) -> None:
    """Refuse a recording whose bodies are ~1000× (or 1/1000×) farther apart than the model's.

    Compares the median distance of every tracked body from the first tracked body in the data
    with the same distances in the model at its file pose (tracker offsets of a few centimetres
    cannot explain a factor of 100).

    Raises:
        DataError: The sizes disagree by more than :data:`UNIT_MISMATCH_RATIO`, with the likely
            unit.
    """
    from kinid.errors import DataError

    bodies = run.chain.bodies
    if len(bodies) < 2:
        return
    with torch.no_grad():
        model_poses = run.model(run.model.qpos0(), frames=bodies)
    data, model = [], []
    reference = run.recording.poses[bodies[0]][:, :3, 3]
    for name in bodies[1:]:
        distance = np.linalg.norm(run.recording.poses[name][:, :3, 3] - reference, axis=1)
        distance = distance[np.isfinite(distance)]
        gap = model_poses[name][:3, 3] - model_poses[bodies[0]][:3, 3]
        if distance.size and float(gap.norm()) > 0.01:
            data.append(float(np.median(distance)))
            model.append(float(gap.norm()))
    if not data:
        return
    ratio = float(np.median(np.asarray(data) / np.asarray(model)))
    if ratio > UNIT_MISMATCH_RATIO or ratio < 1.0 / UNIT_MISMATCH_RATIO:
        guess = (
            "millimetres: pass --units mm"
            if ratio > 1.0
            else "kilometres, or the model is not in metres"
        )
        raise DataError(
            f"the tracked bodies are {ratio:.3g}× farther apart than in the model "
            f"({np.median(data):.4g} vs {np.median(model):.4g} in metres); the data look like "
            f"{guess}",
            path=run.recording.source,
        )


def functional_start(run: IdentifyRun) -> dict:
    """An analytic start from the data: functional joint lines and tracker offsets.

    Tracked bodies are visited parent first. For each tracked body below a tracked parent:

    - when a single hinge joins them, or one of several hinges carries most of their relative
      rotation (planarity ≥ :data:`DOMINANT_PLANARITY`, a knee's flexion), that hinge's line is
      put on the functional axis and pivot of their relative motion (:mod:`kinid.identify.functional`).
      Below the anchor this is done by choosing the anchor's tracker offset (a gauge of the
      whole chain), further down by setting the hinge's own axis and point;
    - the body's tracker offset is set so that the model reproduces the data at a reference
      frame (the frame of median angle for a hinge, else the most central relative pose) with the
      model's reference coordinates; for a hinge, at the angle that puts the middle of the
      observed motion on the middle of the joint's range (:func:`_reference_angle`).

    Other joints keep the model file's geometry. With ``init="auto"`` this
    runs for every anchored chain; ``init="file"`` keeps the file's geometry and body-frame
    trackers.

    Returns:
        ``{"method": "file"}``, or ``{"method": "functional", "pairs": {...}}`` with the
        diagnostics of each pair (joint placed, axis planarity, pivot RMS).

    Raises:
        ConfigError: ``--init functional`` on a chain without a tracked root segment.
    """
    config, chain = run.config, run.chain
    if config.init == "file" or (config.init == "auto" and chain.anchor is None):
        return {"method": "file"}
    if chain.anchor is None:
        raise ConfigError(
            "--init functional needs a tracked root segment to start from; tracked: "
            + ", ".join(chain.bodies)
        )
    parents = chain.tracked_parents()
    order, pending = [chain.anchor], [chain.anchor]
    while pending:
        top = pending.pop(0)
        below = [i for i, p in enumerate(parents) if p == top]
        order.extend(below)
        pending.extend(below)
    pairs = {}
    for child in order[1:]:
        pairs[chain.bodies[child]] = _start_pair(run, parents[child], child)
    return {"method": "functional", "pairs": pairs}


def _start_pair(run: IdentifyRun, parent: int, child: int) -> dict:
    """Functional start of one tracked pair (see :func:`functional_start`)."""
    from kinid.errors import DataError
    from kinid.identify.functional import hinge_axis, pivot_point, relative_poses, rotation_between
    from kinid.identify.gauge import is_hinge

    chain, model = run.chain, run.model
    parent_name, child_name = chain.bodies[parent], chain.bodies[child]
    frames = run.dataset.train_frames
    relative = relative_poses(
        run.recording.poses[parent_name][frames], run.recording.poses[child_name][frames]
    )
    path, frame = [], child_name
    while frame is not None and frame != parent_name:
        path.append(frame)
        frame = model.parent(frame)
    path.reverse()  # frames below the parent, down to the child
    moving = [(f, j) for f in path for j in model.frame_joint_names(f) if model.joint(j).ndof]
    index = {n: i for i, n in enumerate(model.frame_names)}
    info: dict = {"parent": parent_name}
    usable = np.isfinite(relative).all(axis=(1, 2))
    rel = relative[usable]
    if len(rel) < 10:
        info["note"] = "fewer than 10 frames with both bodies measured: file geometry"
        return info
    axis_a = None
    hinges = [(f, j) for f, j in moving if is_hinge(model.joint(j))]
    if hinges and len(hinges) == len(moving):
        try:
            axis_a, _, planarity = hinge_axis(relative)
            pivot_a, _, pivot_rms = pivot_point(relative)
        except DataError as exc:
            info["note"] = f"no functional axis ({exc}): file geometry"
        else:
            if len(hinges) > 1 and planarity < DOMINANT_PLANARITY:
                info["note"] = (
                    f"{len(hinges)} hinges and no dominant one (planarity {planarity:.2f}): "
                    "file geometry"
                )
                axis_a = None
            else:  # one hinge, or one that carries most of the motion (a knee's flexion)
                chosen = _closest_hinge(model, parent_name, hinges, axis_a)
                info.update(joint=chosen[1], axis_planarity=planarity, pivot_rms_mm=pivot_rms)
    with torch.no_grad():
        q0 = model.qpos0()
        zeros = torch.zeros(model.n_dof, dtype=torch.float64)
        if axis_a is not None:
            owner, joint = chosen
            module = model.joint(joint)
            at_zero = model(zeros, frames=[parent_name])[parent_name].cpu().double().numpy()
            joint_pose = model.joint_frame_poses(zeros)[joint].cpu().double().numpy()
            in_parent = np.linalg.inv(at_zero) @ joint_pose  # joint frame in the parent body
            axis_j = module.axis.cpu().double().numpy()
            point_j = module.point.detach().cpu().double().numpy()
            axis_m = in_parent[:3, :3] @ axis_j
            point_m = in_parent[:3, :3] @ point_j + in_parent[:3, 3]
            if float(axis_a @ axis_m) < 0:  # the data fix the line, not its sense
                axis_a = -axis_a
            tracker_p = model.frame_transforms[index[chain.trackers[parent]]]
            if parent == chain.anchor:  # move the whole chain: the anchor's offset is a gauge
                rotation = rotation_between(axis_m, axis_a)
                measured_from_body = np.eye(4)
                measured_from_body[:3, :3] = rotation
                measured_from_body[:3, 3] = pivot_a - rotation @ point_m
                tracker_p.set_matrix(np.linalg.inv(measured_from_body))
            else:  # put the hinge itself on the line, given the parent's tracker
                offset = tracker_p.matrix()  # tracker in the parent body
                axis_p = offset[:3, :3] @ axis_a
                pivot_p = offset[:3, :3] @ pivot_a + offset[:3, 3]
                to_joint = np.linalg.inv(in_parent)
                axis_new = to_joint[:3, :3] @ axis_p
                point_new = to_joint[:3, :3] @ pivot_p + to_joint[:3, 3]
                module.axis_raw.copy_(torch.as_tensor(axis_new).to(module.axis_raw))
                module.point.copy_(torch.as_tensor(point_new).to(module.point))
            reference, q_reference = _reference_angle(rel, axis_a, model, joint)
            q0 = q0.clone()
            q0[model.joint_columns(joint)[0]] = q_reference
            info["reference_angle_deg"] = math.degrees(q_reference)
        else:
            reference = _central_frame(rel)
        body_names = [parent_name, child_name]
        at_q0 = {n: p.cpu().double().numpy() for n, p in model(q0, frames=body_names).items()}
        parent_offset = model.frame_transforms[index[chain.trackers[parent]]].matrix()
        child_offset = (
            np.linalg.inv(at_q0[child_name]) @ at_q0[parent_name] @ parent_offset @ rel[reference]
        )
        model.frame_transforms[index[chain.trackers[child]]].set_matrix(child_offset)
    return info


DOMINANT_PLANARITY = 0.8
"""Share of the relative rotation one hinge of several must carry to start on the data's axis."""


def _closest_hinge(model, parent: str, hinges: list[tuple[str, str]], axis: np.ndarray):
    """The hinge whose axis (in the parent body, at zero angles) is closest to ``axis``."""
    with torch.no_grad():
        zeros = torch.zeros(model.n_dof, dtype=torch.float64)
        at_zero = model(zeros, frames=[parent])[parent].cpu().double().numpy()
        poses = model.joint_frame_poses(zeros)
    best, best_cos = hinges[0], -1.0
    for owner, joint in hinges:
        rot = np.linalg.inv(at_zero)[:3, :3] @ poses[joint].cpu().double().numpy()[:3, :3]
        cos = abs(float(axis @ (rot @ model.joint(joint).axis.detach().cpu().double().numpy())))
        if cos > best_cos:
            best, best_cos = (owner, joint), cos
    return best


def _reference_angle(rel: np.ndarray, axis: np.ndarray, model, joint: str) -> tuple[int, float]:
    """The frame of median angle about ``axis``, and the joint angle to give it.

    The data's angles are known up to an offset. It is chosen so that the middle of the observed
    range of motion falls on the middle of the joint's range in the model (its reference
    position when unlimited): a knee that flexes 0-110° in the data starts as one that flexes
    within the model's 0-120°, not shifted by half its range. With several joints between the
    two bodies that offset is not a gauge: the other joints' axes sit at the model's angles.
    """
    from kinid.identify.functional import rotation_vectors

    reference = rel[len(rel) // 2, :3, :3]
    angle = rotation_vectors(rel[:, :3, :3] @ reference.T) @ axis
    median = int(np.argsort(angle)[len(angle) // 2])
    relative = angle - angle[median]  # angles with the median frame at 0
    module = model.joint(joint)
    centre = float(model.qpos0()[model.joint_columns(joint)[0]])
    if module.range is not None and all(math.isfinite(v) for v in module.range):
        centre = 0.5 * (module.range[0] + module.range[1])
    observed_centre = 0.5 * (float(relative.max()) + float(relative.min()))
    return median, centre - observed_centre


def _central_frame(rel: np.ndarray) -> int:
    """Index of the relative pose closest (in rotation) to the mean of all of them."""
    from kinid.identify.functional import rotation_vectors

    reference = rel[len(rel) // 2, :3, :3]
    vectors = rotation_vectors(rel[:, :3, :3] @ reference.T)
    return int(np.argmin(np.linalg.norm(vectors - vectors.mean(0), axis=1)))


POORLY_DETERMINED_DEG = 2.0
"""Axis standard error above which a joint is reported as poorly determined by the data."""
POORLY_DETERMINED_MM = 5.0
"""Line standard error above which a joint is reported as poorly determined by the data."""


SMALL_MOTION_DEG = 10.0
"""Range of motion below which a poorly determined hinge is said to move too little."""
NEAR_PARALLEL_DEG = 10.0
"""Angle below which two axes between the same tracked bodies count as near-parallel."""


def _diagnose(run: IdentifyRun, joints: dict) -> None:
    """Add each joint's range of motion and its nearest other axis on the same path."""
    angles = run.angles
    for name, entry in joints.items():
        module = run.model.joint(name)
        columns = run.model.joint_columns(name)
        if angles is not None and len(columns) == 1 and module.angular:
            values = angles[:, columns[0]]
            values = values[np.isfinite(values)]
            if values.size:
                entry["range_of_motion_deg"] = float(np.degrees(values.max() - values.min()))
        nearest = None
        for other, candidate in joints.items():
            same_path = (candidate["parent_frame"], candidate["child_frame"]) == (
                entry["parent_frame"],
                entry["child_frame"],
            )
            if other == name or not same_path or candidate["axis_in_parent"] is None:
                continue
            if entry["axis_in_parent"] is None:
                continue
            cos = abs(float(np.dot(entry["axis_in_parent"], candidate["axis_in_parent"])))
            angle = float(np.degrees(np.arccos(min(1.0, cos))))
            if nearest is None or angle < nearest["angle_deg"]:
                nearest = {"joint": other, "angle_deg": angle}
        if nearest is not None:
            entry["nearest_axis"] = nearest


def _identifiability(std: dict, entry: dict | None = None) -> str:
    """``well determined`` or a short reason why the data does not pin the joint down.

    Args:
        std: The joint's standard errors.
        entry: Its report entry, with ``range_of_motion_deg`` and ``nearest_axis`` when known,
            which name the likely cause.
    """
    reasons = []
    axis = [v for k, v in std.items() if k.startswith("axis") and v is not None]
    line = [v for k, v in std.items() if k.startswith("point") and v is not None]
    if (axis and math.isinf(min(axis))) or (line and math.isinf(min(line))):
        return (
            "not determined by the data: the fit is the same along a direction that moves it "
            "(a redundant joint, or more joints than the tracked poses can separate)"
        )
    if axis and min(axis) > POORLY_DETERMINED_DEG:
        reasons.append(f"axis std {min(axis):.1g}° > {POORLY_DETERMINED_DEG:g}°")
    if line and min(line) > POORLY_DETERMINED_MM:
        reasons.append(f"line std {min(line):.2g} mm > {POORLY_DETERMINED_MM:g} mm")
    if not reasons:
        return "well determined"
    entry = entry or {}
    causes = []
    motion = entry.get("range_of_motion_deg")
    if motion is not None and motion < SMALL_MOTION_DEG:
        causes.append(f"it moves only {motion:.2g}° in the data")
    nearest = entry.get("nearest_axis")
    if nearest is not None and nearest["angle_deg"] < NEAR_PARALLEL_DEG:
        causes.append(f"its axis is {nearest['angle_deg']:.2g}° from {nearest['joint']}'s")
    if not causes:
        causes.append("too little motion, or redundant with another joint")
    return "poorly determined: " + ", ".join(reasons) + " (" + "; ".join(causes) + ")"


def _encoder_options(encoder) -> dict:
    options = getattr(encoder, "options", {})
    return {k: list(v) if isinstance(v, tuple) else v for k, v in options.items()}


def _fit_encoder(run: IdentifyRun, label: str, final_lr_fraction: float) -> TrainOutcome:
    """Train only the encoder (geometry frozen) for the run's warm-up epochs."""
    epochs = run.config.warmup_epochs
    settings = replace(
        run.config.train,
        epochs=epochs,
        eval_every=epochs,
        time_budget=None,
        final_lr_fraction=final_lr_fraction,
        restore_best=False,
    )
    trainer = Trainer(
        run.chain, run.encoder, run.regularizer, run.dataset, [], settings, run.generator
    )
    # a checkpointed run is resumable: Ctrl-C stops it instead of ending the warm-up early
    return trainer.run(_forward(run, label), stop_on_interrupt=run.checkpoint is None)


def _forward(run: IdentifyRun, label: str):
    if run.progress is None:
        return None
    return lambda row: run.progress(label, row)


def _metrics(run: IdentifyRun) -> dict:
    """Train/validation errors of the current state, overall and per body."""
    dataset, chain = run.dataset, run.chain
    summary: dict = {}
    per_body: dict = {name: {} for name in dataset.bodies}
    for label, frames in (("train", dataset.train_frames), ("val", dataset.val_frames)):
        if len(frames) == 0:
            continue
        _, pred = encode_frames(run.encoder, chain, dataset, frames)
        batch = dataset.batch(frames, pred.device)
        errors = reported_errors(pred, batch.world, batch.mask, dataset.anchor)
        for key in ("mse", "pos_rmse_mm", "rot_rmse_deg"):
            summary[f"{label}_{key}"] = errors[key]
        for index, name in enumerate(dataset.bodies):
            only = torch.zeros_like(batch.mask)
            only[:, index] = batch.mask[:, index]
            body = pose_errors(pred, batch.world, only)
            per_body[name][label] = {k: body[k] for k in ("mse", "pos_rmse_mm", "rot_rmse_deg")}
    return {"summary": summary, "per_body": per_body}


IK_METRIC_FRAMES = 5000
"""Most validation frames (evenly spaced) whose angles are solved by IK for the model's own fit."""


def _ik_metrics(run: IdentifyRun) -> dict:
    """Validation errors of the identified model itself: each frame's angles solved by IK.

    The ``val_*`` metrics go through the encoder (the reference's measure); these say how well
    the geometry explains the held-out frames when the angles are the best ones
    (``val_ik_mse``, ``val_ik_pos_rmse_mm``, ``val_ik_rot_rmse_deg``).
    """
    from kinid.identify.ik import solve_ik

    dataset, chain, train = run.dataset, run.chain, run.config.train
    frames = dataset.val_frames
    if len(frames) == 0:
        return {}
    if len(frames) > IK_METRIC_FRAMES:
        pick = np.linspace(0, len(frames) - 1, IK_METRIC_FRAMES).round().astype(int)
        frames = frames[np.unique(pick)]
    start, _ = encode_frames(run.encoder, chain, dataset, frames)
    batch = dataset.batch(frames, start.device)
    q = solve_ik(chain, batch, start, pos_scale=train.pos_scale, rot_scale=train.rot_scale)
    with torch.no_grad():
        pred = chain(q, batch.anchor)
    errors = reported_errors(pred, batch.world, batch.mask, dataset.anchor)
    return {f"val_ik_{key}": errors[key] for key in ("mse", "pos_rmse_mm", "rot_rmse_deg")}


def identify(
    model: KinematicModel,
    recording: Recording,
    config: IdentifyConfig | None = None,
    *,
    stages: Sequence[Stage] = DEFAULT_STAGES,
    progress: Callable[[str, HistoryRow], None] | None = None,
    checkpoint: Checkpointer | None = None,
    refine_progress: Callable[[int, float], None] | None = None,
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

    Returns:
        The finished run: learned model, angles, report.

    Raises:
        KinidError: Bad configuration (``ConfigError``), unknown plugin or body names
            (``UnknownNameError``), unusable data (``DataError``), a checkpoint of another
            configuration (``CheckpointError``). A directory the checkpointer created for this
            run is removed again when such an error ends it.
    """
    from kinid.errors import KinidError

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
                if getattr(stage, "rerun_on_resume", isinstance(stage, PrepareStage)):
                    stage.run(run)
                continue
            if not restored:
                checkpoint.restore(run)
                restored = True
            began = time.perf_counter()
            stage.run(run)
            run.timing[stage.name] = time.perf_counter() - began
            if checkpoint is not None:
                checkpoint.stage_done(run, stage.name)
        if not restored:
            checkpoint.restore(run)
    except KinidError:
        if checkpoint is not None:
            checkpoint.discard()
        raise
    earlier = sum(v for k, v in run.timing.items() if k in done and k != "total")
    run.timing["total"] = earlier + time.perf_counter() - start
    if run.report:
        run.report["timing"] = {k: round(v, 4) for k, v in run.timing.items()}
    return run
