"""The ``kinid`` command line.

Every :class:`kinid.KinidError` raised by a command is turned into a one-line
``click.ClickException`` in :class:`_KinidGroup`, so a user never sees a traceback for bad input.
Plugins add commands through the ``register_commands(cli)`` hook.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from kinid import __version__
from kinid.errors import KinidError

__all__ = ["cli"]


class _KinidGroup(click.Group):
    """A click group that shows kinid errors as one line with a non-zero exit.

    It also takes extra commands from plugins' ``register_commands`` hook.
    """

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except KinidError as exc:
            raise click.ClickException(str(exc)) from exc
        except click.UsageError as exc:
            exc.ctx = None  # one line: click prints the usage header only when ctx is set
            raise

    def _plugin_commands(self) -> dict[str, click.Command]:
        from kinid.plugins.manager import get_plugin_manager

        extra = click.Group()
        try:
            get_plugin_manager().hook.register_commands(cli=extra)
        except KinidError as exc:  # a broken plugin must not make every command unusable
            click.echo(f"kinid: warning: {exc}", err=True)
        return {k: v for k, v in extra.commands.items() if k not in self.commands}

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self._plugin_commands()))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        return super().get_command(ctx, cmd_name) or self._plugin_commands().get(cmd_name)


@click.group(cls=_KinidGroup)
@click.version_option(__version__, prog_name="kinid")
def cli() -> None:
    """Identify kinematic models (joint axes, positions, tracker offsets) from motion data."""


@cli.command()
@click.option("--all", "show_all", is_flag=True, help="Include kinid's built-in plugins.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def plugins(show_all: bool, as_json: bool) -> None:
    """List installed plugins: name, hooks, version."""
    from kinid.plugins.manager import list_plugins

    infos = list_plugins(include_builtin=show_all)
    if as_json:
        rows = [
            {"name": i.name, "hooks": list(i.hooks), "version": i.version, "builtin": i.builtin}
            for i in infos
        ]
        click.echo(json.dumps(rows, indent=2))
        return
    if not infos:
        click.echo("no third-party plugins installed (use --all to include built-ins)")
        return
    width = max(len(i.name) for i in infos)
    for info in infos:
        tag = " (built-in)" if info.builtin else ""
        click.echo(f"{info.name:<{width}}  {info.version or '?':<10} {', '.join(info.hooks)}{tag}")


@cli.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
def show(model_path: Path) -> None:
    """Print a model's frames and joints (q's columns, types, axes, points, limits)."""
    from kinid.model.load import load_robot

    model = load_robot(model_path)
    click.echo(
        f"model {model.name!r} from {model_path}: {len(model.frame_names)} frames, "
        f"{model.n_dof} DOF"
    )
    click.echo("frames:")
    for name in model.frame_names:
        depth = 0
        parent = model.parent(name)
        while parent is not None:
            depth += 1
            parent = model.parent(parent)
        joints = model.frame_joint_names(name)
        suffix = f"  [{', '.join(joints)}]" if joints else ""
        click.echo(f"  {'  ' * depth}{name} ({model.frame_kind(name)}){suffix}")
    click.echo("joints:")
    for name, joint in model.joints().items():
        spec = joint.to_spec()
        limits = "" if spec.range is None else f" range=[{spec.range[0]:.4g}, {spec.range[1]:.4g}]"
        leader = model.mimic_of(name)
        mimic = "" if leader is None else f" (mimics {leader[0]}: x{leader[1]:g} {leader[2]:+g})"
        columns = [model.joint_names[c] for c in model.joint_columns(name)]
        axis = " ".join(f"{v:+.4f}" for v in spec.axis)
        point = " ".join(f"{v:+.4f}" for v in spec.pos)
        click.echo(
            f"  {name}: {joint.type_name}{mimic} axis=({axis}) point=({point}){limits}"
            + (f" q columns: {', '.join(columns)}" if len(columns) > 1 else "")
        )
    click.echo("q columns: " + (", ".join(model.joint_names) or "(none)"))


@cli.command()
@click.argument("model_path", metavar="MODEL", type=click.Path(path_type=Path))
@click.argument("out_path", metavar="OUT", type=click.Path(path_type=Path))
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
def convert(model_path: Path, out_path: Path, force: bool) -> None:
    """Convert MODEL to OUT (URDF ↔ MJCF by OUT's extension: .urdf, .xml, .mjcf)."""
    from kinid.atomic import check_output_file
    from kinid.model.load import MODEL_SUFFIXES, load_robot

    kind = MODEL_SUFFIXES.get(out_path.suffix.lower())
    if kind is None:
        raise click.BadParameter(
            f"unknown extension {out_path.suffix!r}; "
            f"use one of {', '.join(sorted(MODEL_SUFFIXES))}",
            param_hint="OUT",
        )
    check_output_file(out_path, force)
    model = load_robot(model_path)
    if kind == "urdf":
        model.to_urdf(out_path)
    else:
        model.to_mjcf(out_path)
    click.echo(f"wrote {out_path}")


class _Progress:
    """A progress bar on stderr fed with training history rows."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.quiet = quiet
        self.total = total
        self.bar = None
        self.done = 0
        self.stage = None
        self.refining = False

    def __call__(self, stage: str, row) -> None:
        if self.quiet:
            return
        if stage != self.stage:
            self.close()
            self.stage = stage
            length = self.total if stage == "autoencoder" else row.epoch
            self.bar = click.progressbar(
                length=max(length, 1),
                label=f"{stage:<11}",
                file=click.get_text_stream("stderr"),
                show_eta=True,
                show_pos=True,
                item_show_func=lambda text: text,
            )
            self.bar.__enter__()
            self.done = 0
        text = (
            f"loss {row.train_loss:.4g}/{row.val_loss:.4g}  val_mse {row.val_mse:.3g}  "
            f"{row.val_pos_rmse_mm:.2f} mm  {row.val_rot_rmse_deg:.2f}°"
        )
        step = max(row.epoch - self.done, 0)
        self.done = row.epoch
        self.bar.update(step, current_item=text)

    def refine(self, iteration: int, cost: float) -> None:
        """One accepted Levenberg-Marquardt step (a line rewritten in place on stderr)."""
        if self.quiet:
            return
        if self.stage != "refine":
            self.close()
            self.stage = "refine"
        stream = click.get_text_stream("stderr")
        stream.write(f"\rrefine       iteration {iteration:3d}  cost {cost:.8g}")
        stream.flush()
        self.refining = True

    def close(self) -> None:
        if self.refining:
            click.get_text_stream("stderr").write("\n")
            self.refining = False
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


def _parse_map(items: tuple[str, ...]) -> dict[str, str]:
    mapping: dict[str, str] = {}
    for item in items:
        for part in item.split(","):
            source, sep, target = part.partition("=")
            if not sep or not source.strip() or not target.strip():
                raise click.BadParameter(
                    f"expected DATA_NAME=MODEL_NAME, got {part!r}", param_hint="--map"
                )
            mapping[source.strip()] = target.strip()
    return mapping


@cli.command()
@click.option(
    "--robot",
    "robot",
    type=click.Path(path_type=Path),
    help="Starting model: URDF (.urdf) or MJCF (.xml, .mjcf).  [required]",
)
@click.option(
    "--data",
    "data",
    type=click.Path(path_type=Path),
    help="Recording: .npz, .csv (kinid wide format) or .npy (with --allow-pickle).  [required]",
)
@click.option(
    "--reg",
    default="ae",
    show_default=True,
    help="Regularizer plugin: ae, ica, vae or an installed one (kinid plugins).",
)
@click.option(
    "--encoder",
    default="mlp",
    show_default=True,
    help="Encoder plugin: mlp (neural IK), direct (per-frame angles) or an installed one.",
)
@click.option(
    "--out",
    "out",
    type=click.Path(path_type=Path),
    default=None,
    help="Output directory [default: kinid-runs/<data name>-NNN].",
)
@click.option("--force", is_flag=True, help="Replace a non-empty --out directory.")
@click.option(
    "--epochs",
    type=click.IntRange(min=0),
    default=None,
    help="Autoencoder epochs [default: 60 before the refinement, 300 with --no-refine].",
)
@click.option(
    "--time-budget",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Stop training after this many seconds (the LR schedule follows it).",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--device", default="cpu", show_default=True, help="cpu or cuda (cuda:N).")
@click.option(
    "--val-fraction",
    type=click.FloatRange(0, 1, max_open=True),
    default=0.1,
    show_default=True,
    help="Share of frames (the last in time) held out.",
)
@click.option(
    "--reg-weight",
    type=click.FloatRange(min=0),
    default=None,
    help="Regularizer weight [default: the plugin's].",
)
@click.option(
    "-E",
    "--encoder-option",
    "encoder_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Encoder option, repeatable (mlp: hidden=256,256,128,64 input=tree|relative|world "
    "scope=subtree|local|all normalize=true activation=leaky_relu precision=float32; "
    "direct: ik_iterations=50).",
)
@click.option(
    "-R",
    "--reg-option",
    "reg_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Regularizer option, repeatable.",
)
@click.option("--batch-size", type=click.IntRange(min=1), default=256, show_default=True)
@click.option(
    "--lr",
    type=click.FloatRange(min=0, min_open=True),
    default=1e-3,
    show_default=True,
    help="Encoder learning rate.",
)
@click.option(
    "--geometry-lr",
    type=click.FloatRange(min=0, min_open=True),
    default=1e-3,
    show_default=True,
    help="Geometry learning rate.",
)
@click.option(
    "--pos-scale-mm",
    type=click.FloatRange(min=0, min_open=True),
    default=1.0,
    show_default=True,
    help="Loss weighting: this position error ...",
)
@click.option(
    "--rot-scale-deg",
    type=click.FloatRange(min=0, min_open=True),
    default=0.25,
    show_default=True,
    help="... weighs as much as this rotation error.",
)
@click.option(
    "--init",
    type=click.Choice(["auto", "file", "functional"]),
    default="auto",
    show_default=True,
    help="Starting geometry: the file's, or (functional) the hinges between tracked bodies on "
    "the data's functional axes and pivots and the trackers from a reference frame (auto: "
    "functional when the root segment is tracked).",
)
@click.option(
    "--refine/--no-refine",
    default=True,
    show_default=True,
    help="Levenberg-Marquardt refinement of geometry and angles after the autoencoder, with "
    "standard errors and identifiability per joint.",
)
@click.option(
    "--warmup-epochs",
    type=click.IntRange(min=0),
    default=20,
    show_default=True,
    help="Epochs fitting only the encoder to the start geometry (and to the refined one).",
)
@click.option(
    "--refine-iterations",
    type=click.IntRange(min=1),
    default=100,
    show_default=True,
    help="Most Levenberg-Marquardt iterations (it stops earlier on convergence).",
)
@click.option(
    "--refine-frames",
    type=click.IntRange(min=1),
    default=5000,
    show_default=True,
    help="Most training frames (evenly spaced) the refinement uses.",
)
@click.option(
    "--robust/--no-robust",
    default=True,
    show_default=True,
    help="Refinement with Huber weights and outlier frames left out (else plain least squares).",
)
@click.option(
    "--learn",
    default=None,
    metavar="GROUPS",
    help="Comma-separated parameter groups to learn [default: all but body_transforms].",
)
@click.option(
    "--map",
    "mapping",
    multiple=True,
    metavar="DATA=MODEL",
    help='Rename data bodies to model bodies, e.g. --map "ZF DP=ZF_DIP" (repeatable).',
)
@click.option(
    "--units",
    type=click.Choice(["m", "cm", "mm"]),
    default=None,
    help="Length unit of the data [default: from the file, else m].",
)
@click.option("--format", "data_format", default=None, help="Data format [default: by extension].")
@click.option(
    "--allow-pickle", is_flag=True, help="Allow a pickled .npy (runs code: trusted files only)."
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar or summary.")
@click.option(
    "--resume",
    "resume",
    type=click.Path(path_type=Path),
    default=None,
    metavar="DIR",
    help="Continue the interrupted run in DIR from its checkpoint (its options are stored "
    "there; others given must agree).",
)
@click.option(
    "--checkpoint-every",
    type=click.FloatRange(min=0),
    default=30.0,
    hidden=True,
    help="Seconds between checkpoints inside training (0: every epoch).",
)
def identify(**opts) -> None:
    """Identify joint axes, positions and tracker offsets of --robot from --data.

    The run checkpoints into its output directory after every stage and every 30 s of training;
    a killed or interrupted run continues with --resume DIR and ends as it would have.
    """
    from kinid.identify.run import identify as run_identify
    from kinid.runs.checkpoint import Checkpointer, file_digest, read_inputs, resume_command
    from kinid.runs.outputs import check_output_dir, next_run_dir, write_run

    ctx = click.get_current_context()
    if opts["resume"] is not None:
        checkpoint = Checkpointer.open(opts["resume"], every=_given(ctx, "checkpoint_every"))
        _check_resume_options(ctx, opts, checkpoint)
        for warning in checkpoint.warnings:
            click.echo(f"kinid: warning: {warning}", err=True)
        config = checkpoint.config()
        out = checkpoint.directory
        model, recording = read_inputs(checkpoint.inputs)
        if not opts["quiet"]:
            click.echo(f"resuming {out} from its checkpoint ({checkpoint.saved})", err=True)
    else:
        for name in ("robot", "data"):
            if opts[name] is None:
                raise click.UsageError(f"Missing option '--{name}' (or --resume DIR).")
        out = opts["out"] or next_run_dir(opts["data"])
        check_output_dir(out, opts["force"])
        config = _identify_config(opts).resolved()
        config.validate()
        _check_plugins(config)
        inputs = {
            "robot": str(opts["robot"]),
            "robot_abs": str(Path(opts["robot"]).resolve()),
            "data": str(opts["data"]),
            "data_abs": str(Path(opts["data"]).resolve()),
            "format": opts["data_format"],
            "allow_pickle": opts["allow_pickle"],
            "units": opts["units"],
            "mapping": _parse_map(opts["mapping"]),
            "options": _stored_options(opts),
        }
        model, recording = read_inputs(inputs, check=False)
        inputs["digests"] = {key: file_digest(inputs[f"{key}_abs"]) for key in ("robot", "data")}
        checkpoint = Checkpointer(
            out, inputs=inputs, every=opts["checkpoint_every"], force=opts["force"]
        )
    quiet = opts["quiet"]
    if not quiet:
        click.echo(f"data: {recording.source}: {recording.summary()}", err=True)
        click.echo(
            f"model: {model.source}: {model.n_dof} DOF ({', '.join(model.joint_names)})", err=True
        )
    progress = _Progress(config.train.epochs, quiet)
    try:
        try:
            run = run_identify(
                model,
                recording,
                config,
                progress=progress,
                checkpoint=checkpoint,
                refine_progress=progress.refine,
            )
        finally:
            progress.close()
        warnings = write_run(run, out)
    except KeyboardInterrupt:
        if checkpoint.saved is None:
            click.echo(
                "kinid: interrupted before the first checkpoint; nothing was written", err=True
            )
        else:
            click.echo(
                f"kinid: interrupted; {out} keeps its checkpoint ({checkpoint.saved}); "
                f"continue with: {resume_command(out)}",
                err=True,
            )
        ctx.exit(130)
    for warning in warnings:
        click.echo(f"kinid: warning: {warning}", err=True)
    if quiet:
        return
    _print_summary(run, out)


_RESUME_FREE = ("resume", "quiet", "checkpoint_every")
"""Options ``--resume`` accepts with any value (they do not change the result)."""


def _given(ctx: click.Context, name: str):
    """The value of option ``name`` when given on the command line (or environment), else None."""
    from click.core import ParameterSource

    source = ctx.get_parameter_source(name)
    if source in (ParameterSource.DEFAULT, None):
        return None
    return ctx.params[name]


def _option_json(value):
    """An option's value as stored in ``run.json`` (paths absolute, tuples as lists)."""
    if isinstance(value, Path):
        return str(value.resolve())
    if isinstance(value, tuple):
        return [_option_json(v) for v in value]
    return value


def _stored_options(opts: dict) -> dict:
    """The options ``--resume`` compares with (all but those free to change, and --force)."""
    return {
        name: _option_json(value)
        for name, value in opts.items()
        if name not in _RESUME_FREE and name != "force"
    }


def _check_resume_options(ctx: click.Context, opts: dict, checkpoint) -> None:
    """Refuse options given with ``--resume`` that contradict the run's own."""
    from kinid.errors import ConfigError

    flags = {p.name: p.opts[-1] for p in ctx.command.params if p.name}
    if _given(ctx, "force") is not None:
        raise ConfigError(
            f"--resume {checkpoint.directory} continues the run; --force (start over) cannot be "
            "combined with it"
        )
    if opts["out"] is not None and Path(opts["out"]).resolve() != checkpoint.directory.resolve():
        raise ConfigError(
            f"--out {opts['out']} contradicts --resume {checkpoint.directory}: the run writes "
            "into its own directory"
        )
    stored = checkpoint.inputs.get("options", {})
    for name, value in opts.items():
        if name in (*_RESUME_FREE, "force", "out") or _given(ctx, name) is None:
            continue
        mine = json.loads(json.dumps(_option_json(value)))
        if name in stored and mine != stored[name]:
            shown = stored[name] if stored[name] not in (None, [], False) else "not given"
            raise ConfigError(
                f"{flags.get(name, name)} {_shown(value)} contradicts the interrupted run in "
                f"{checkpoint.directory} (started with {shown}); --resume takes the run's "
                "options, drop it"
            )


def _shown(value) -> str:
    if isinstance(value, tuple):
        return " ".join(str(v) for v in value) or "(none)"
    return str(value)


def _identify_config(opts: dict):
    """The :class:`kinid.identify.run.IdentifyConfig` of the ``identify`` command's options."""
    import math

    from kinid.identify.run import IdentifyConfig
    from kinid.identify.training import TrainSettings
    from kinid.options import parse_key_values

    learn = None
    if opts["learn"]:
        learn = tuple(g.strip() for g in opts["learn"].split(",") if g.strip())
    config = IdentifyConfig(
        reg=opts["reg"],
        encoder=opts["encoder"],
        reg_weight=opts["reg_weight"],
        encoder_options=parse_key_values(opts["encoder_options"], "--encoder-option"),
        reg_options=parse_key_values(opts["reg_options"], "--reg-option"),
        val_fraction=opts["val_fraction"],
        seed=opts["seed"],
        device=opts["device"],
        learn=learn,
        init=opts["init"],
        refine=opts["refine"],
        robust=opts["robust"],
        refine_iterations=opts["refine_iterations"],
        warmup_epochs=opts["warmup_epochs"],
        refine_frames=opts["refine_frames"],
        train=TrainSettings(
            epochs=opts["epochs"],
            time_budget=opts["time_budget"],
            batch_size=opts["batch_size"],
            lr=opts["lr"],
            geometry_lr=opts["geometry_lr"],
            pos_scale=opts["pos_scale_mm"] * 1e-3,
            rot_scale=math.radians(opts["rot_scale_deg"]),
        ),
    )
    return config


def _check_plugins(config) -> None:
    """Fail on unknown plugin names or options before any data is read."""
    from kinid.plugins.manager import encoders, regularizers

    reg_cls = regularizers().get(config.reg, context="--reg")
    encoders().get(config.encoder, context="--encoder")
    reg_cls(config.reg_weight, **config.reg_options)


def _print_summary(run, out: Path) -> None:
    report = run.report
    nan = float("nan")
    m = report["metrics"]
    click.echo(
        f"val_mse {m.get('val_mse', nan):.3g} (train {m.get('train_mse', nan):.3g})"
        f"  val position RMSE {m.get('val_pos_rmse_mm', float('nan')):.3f} mm"
        f"  rotation RMSE {m.get('val_rot_rmse_deg', float('nan')):.3f}°"
        f"  [{report['training']['stop_reason']}, {run.timing['total']:.1f} s]"
    )
    if "val_ik_pos_rmse_mm" in m:
        click.echo(
            f"model fit on the validation frames, angles by IK: {m['val_ik_pos_rmse_mm']:.3f} mm"
            f"  {m['val_ik_rot_rmse_deg']:.3f}°  (val_mse {m['val_ik_mse']:.3g})"
        )
    for name, joint in report["joints"].items():
        parts = [f"{name} ({joint['type']})"]
        for side in ("parent", "child"):
            frame = joint[f"{side}_frame"]
            if frame is None:
                continue
            axis = joint[f"axis_in_{side}"]
            point = joint[f"point_in_{side}"]
            axis_text = "" if axis is None else "axis " + " ".join(f"{v:+.4f}" for v in axis) + " "
            point_text = " ".join(f"{1e3 * v:+.2f}" for v in point)
            std = joint.get("std", {})
            error = ""
            if f"point_in_{side}_mm" in std:
                axis_std = std.get(f"axis_in_{side}_deg")
                error = (f" ± {axis_std:.3f}° / " if axis_std is not None else " ± ") + (
                    f"{std[f'point_in_{side}_mm']:.3f} mm"
                )
            parts.append(f"in {frame}: {axis_text}point ({point_text}) mm{error}")
        click.echo("  " + "  |  ".join(parts))
        verdict = joint.get("identifiability", "")
        if verdict.startswith("poorly"):
            click.echo(f"    warning: {name} is {verdict}")
    refinement = report.get("refinement")
    if refinement:
        outliers = refinement.get("outlier_frames", {}).get("count", 0)
        state = (
            "converged" if refinement["converged"] else "NOT converged (raise --refine-iterations)"
        )
        click.echo(
            f"refinement: {refinement['iterations']} iterations, {state}, on "
            f"{refinement['frames']} frames; {outliers} outlier frames left out"
        )
    click.echo(f"wrote {out}/: " + ", ".join(sorted(p.name for p in Path(out).iterdir())))


@cli.command()
@click.option(
    "--robot",
    "robot",
    required=True,
    type=click.Path(path_type=Path),
    help="The true model (URDF or MJCF).",
)
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(path_type=Path),
    help="Directory for data.npz and truth.json.",
)
@click.option("--frames", type=click.IntRange(min=1), default=5000, show_default=True)
@click.option(
    "--rate",
    type=click.FloatRange(min=0, min_open=True),
    default=100.0,
    show_default=True,
    help="Frame rate (Hz).",
)
@click.option("--noise-mm", type=click.FloatRange(min=0), default=0.5, show_default=True)
@click.option("--noise-deg", type=click.FloatRange(min=0), default=0.2, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--track",
    default=None,
    metavar="BODIES",
    help="Comma-separated bodies to record [default: the root and every moving body].",
)
@click.option(
    "--dropout",
    type=click.FloatRange(0, 1, max_open=True),
    default=0.0,
    show_default=True,
    help="Share of frames each body is missing (gaps of 5-50 frames).",
)
@click.option(
    "--tracker-offsets",
    is_flag=True,
    help="Record each body through an unknown cluster frame (<= 25°, <= 3 cm from the body).",
)
@click.option(
    "--perturb-deg",
    type=click.FloatRange(min=0),
    default=0.0,
    show_default=True,
    help="Tilt of every joint axis in start.urdf / start.xml.",
)
@click.option(
    "--perturb-mm",
    type=click.FloatRange(min=0),
    default=0.0,
    show_default=True,
    help="Shift of every joint point in start.urdf / start.xml.",
)
@click.option("--force", is_flag=True, help="Replace a non-empty --out directory.")
def simulate(
    robot,
    out,
    frames,
    rate,
    noise_mm,
    noise_deg,
    seed,
    track,
    dropout,
    tracker_offsets,
    perturb_deg,
    perturb_mm,
    force,
) -> None:
    """Synthetic recording of --robot (data.npz), its true joints (truth.json), a start model.

    start.urdf / start.xml are --robot with its axes tilted by --perturb-deg and its points moved
    by --perturb-mm: what a user would start `kinid identify` from.
    """
    from kinid.atomic import atomic_write_text
    from kinid.errors import ExportError
    from kinid.model.load import load_robot
    from kinid.recording.io import write_recording
    from kinid.runs.outputs import check_output_dir, replace_dir_atomically
    from kinid.tools.simulate import perturb
    from kinid.tools.simulate import simulate as run_simulate

    check_output_dir(out, force)
    model = load_robot(robot)
    bodies = None if track is None else [b.strip() for b in track.split(",") if b.strip()]
    recording, truth, _ = run_simulate(
        model,
        frames,
        rate=rate,
        noise_mm=noise_mm,
        noise_deg=noise_deg,
        seed=seed,
        track=bodies,
        dropout=dropout,
        tracker_offsets=tracker_offsets,
    )
    start = perturb(model, perturb_deg, perturb_mm, seed=seed)
    written = ["data.npz", "truth.json"]

    def write(staging: Path) -> None:
        write_recording(recording, staging / "data.npz")
        atomic_write_text(staging / "truth.json", json.dumps(truth, indent=2) + "\n")
        for name, writer in (("start.urdf", start.to_urdf), ("start.xml", start.to_mjcf)):
            try:
                writer(staging / name)
                written.append(name)
            except ExportError as exc:
                click.echo(f"kinid: warning: {name} not written: {exc}", err=True)

    replace_dir_atomically(out, write)
    click.echo(f"wrote {out}/: {', '.join(written)} ({recording.summary()})")


@cli.command()
@click.option(
    "--robot",
    "robots",
    required=True,
    multiple=True,
    type=click.Path(path_type=Path),
    help="Starting model (repeatable: one grid row per model).",
)
@click.option(
    "--data",
    "data",
    required=True,
    type=click.Path(path_type=Path),
    help="The recording every run uses.",
)
@click.option(
    "--reg",
    "regs",
    multiple=True,
    default=("ae", "ica", "vae"),
    show_default=True,
    help="Regularizers (repeatable).",
)
@click.option(
    "--seeds",
    type=click.IntRange(min=1),
    default=3,
    show_default=True,
    help="Independent runs per cell (seeds 0..N-1).",
)
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Runs in parallel [default: the number of CPU cores].",
)
@click.option("--out", "out", required=True, type=click.Path(path_type=Path))
@click.option("--force", is_flag=True, help="Replace a non-empty --out directory.")
@click.option("--epochs", type=click.IntRange(min=0), default=300, show_default=True)
@click.option(
    "--init",
    type=click.Choice(["auto", "file", "functional"]),
    default="auto",
    show_default=True,
    help="Starting geometry of every run (as for identify).",
)
@click.option(
    "--refine/--no-refine",
    default=False,
    show_default=True,
    help="Add the refinement to every run (the paper's experiments are the autoencoder alone).",
)
@click.option("--encoder", default="mlp", show_default=True)
@click.option("--map", "mapping", multiple=True, metavar="DATA=MODEL")
@click.option("--units", type=click.Choice(["m", "cm", "mm"]), default=None)
@click.option("--format", "data_format", default=None)
@click.option("-q", "--quiet", is_flag=True)
def compare(
    robots,
    data,
    regs,
    seeds,
    jobs,
    out,
    force,
    epochs,
    init,
    refine,
    encoder,
    mapping,
    units,
    data_format,
    quiet,
) -> None:
    """Run a grid of models × regularizers × seeds on one recording; tables and figures."""
    import shutil

    from kinid.model.load import load_robot
    from kinid.plugins.manager import regularizers
    from kinid.recording.io import read_recording
    from kinid.runs.outputs import check_output_dir
    from kinid.tools.grid import make_grid, run_grid

    check_output_dir(out, force)
    for reg in regs:
        regularizers().get(reg, context="--reg")
    read = {"format": data_format, "units": units, "mapping": _parse_map(mapping) or None}
    recording = read_recording(data, **read)  # fail early on bad data
    for robot in robots:
        load_robot(robot)
    if not quiet:
        click.echo(f"data: {data}: {recording.summary()}", err=True)
    labels = _labels(robots)
    tasks = make_grid(
        robots,
        data,
        list(regs),
        seeds,
        out,
        labels=labels,
        config={"epochs": epochs, "encoder": encoder, "init": init, "refine": refine},
        read=read,
    )
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / "grid.json").write_text(json.dumps([t.__dict__ for t in tasks], indent=2) + "\n")
    done = [0]

    def progress(record):
        done[0] += 1
        if quiet:
            return
        task = record["task"]
        what = (
            f"error: {record['error']}"
            if "error" in record
            else f"val_mse {record['metrics']['val_mse']:.3g} in {record['seconds']:.0f} s"
        )
        click.echo(
            f"[{done[0]}/{len(tasks)}] {task['label']} {task['reg']} seed {task['seed']}: {what}",
            err=True,
        )

    run_grid(tasks, jobs=jobs, progress=progress)
    table = _write_grid_outputs(out, tasks)
    if not quiet:
        click.echo(table)
        click.echo(f"wrote {out}/: table.md, table.csv, figures, runs/")


def _labels(robots) -> list[str]:
    stems = [Path(r).stem for r in robots]
    if len(set(stems)) == len(stems):
        return stems
    return [f"{i}-{stem}" for i, stem in enumerate(stems)]


def _write_grid_outputs(out: Path, tasks) -> str:
    """table.md, table.csv and the figures of a finished grid."""
    from kinid.model.load import load_robot
    from kinid.tools.grid import csv_table, markdown_table, summarize
    from kinid.tools.plotting import plot_angle_trajectories, plot_axes_3d, plot_loss_curves

    rows = summarize(tasks)
    table = markdown_table(rows)
    (out / "table.md").write_text(table)
    (out / "table.csv").write_text(csv_table(rows))
    runs: dict = {}
    for task in tasks:
        if (Path(task.out) / "report.json").exists():
            runs.setdefault(task.cell, []).append(Path(task.out))
    if runs:
        plot_loss_curves(runs, out / "loss_curves.png")
    for label in sorted({t.label for t in tasks}):
        first = {reg: dirs[0] for (model, reg), dirs in runs.items() if model == label}
        if not first:
            continue
        robot = next(t.robot for t in tasks if t.label == label)
        reg, run_dir = sorted(first.items())[0]
        plot_axes_3d(
            load_robot(robot),
            load_robot(run_dir / "identified.urdf"),
            out / f"axes_{label}.png",
            title=f"{label} ({reg}, seed 0): initial vs identified",
        )
        if len(first) > 1:
            plot_angle_trajectories(
                {reg: d for reg, d in sorted(first.items())}, out / f"angles_{label}.png"
            )
    return table


@cli.command()
@click.argument("directory", type=click.Path(path_type=Path, exists=True, file_okay=False))
def plot(directory: Path) -> None:
    """Redraw the figures of a `kinid identify` or `kinid compare` output directory."""
    from kinid.errors import DataError
    from kinid.model.load import load_robot
    from kinid.tools.grid import GridTask
    from kinid.tools.plotting import plot_axes_3d

    if (directory / "grid.json").exists():
        tasks = [GridTask(**t) for t in json.loads((directory / "grid.json").read_text())]
        _write_grid_outputs(directory, tasks)
        click.echo(f"redrew the figures of {directory}")
        return
    report_path = directory / "report.json"
    if not report_path.exists():
        raise DataError(
            "not a kinid identify or compare output (no report.json or grid.json)", path=directory
        )
    report = json.loads(report_path.read_text())
    source = report["model"]["source"]
    plot_axes_3d(
        load_robot(source), load_robot(directory / "identified.urdf"), directory / "axes.png"
    )
    click.echo(f"wrote {directory / 'axes.png'}")


@cli.command("data")
@click.argument("data_path", metavar="DATA", type=click.Path(path_type=Path))
@click.option("--format", "data_format", default=None, help="Data format [default: detected].")
@click.option("--units", type=click.Choice(["m", "cm", "mm"]), default=None)
@click.option("--allow-pickle", is_flag=True, help="Allow a pickled .npy (trusted files only).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def data_command(data_path: Path, data_format, units, allow_pickle: bool, as_json: bool) -> None:
    """Describe a recording: format, frames, bodies, rate, missing share per body."""
    import numpy as np

    from kinid.recording.io import read_recording

    recording = read_recording(
        data_path, format=data_format, units=units, allow_pickle=allow_pickle
    )
    tracked = recording.tracked()
    info = {
        "file": str(data_path),
        "format": recording.meta.get("format"),
        "frames": recording.n_frames,
        "rate_hz": recording.rate(),
        "units_in_file": recording.units,
        "missing_fraction": recording.missing_fraction(),
        "bodies": {
            name: {
                "missing_fraction": float(1.0 - flags.mean()),
                "position_range_m": float(
                    np.nanmax(np.ptp(recording.poses[name][flags][:, :3, 3], axis=0))
                ),
            }
            for name, flags in tracked.items()
        },
        "meta": recording.meta,
    }
    if as_json:
        click.echo(json.dumps(info, indent=2, default=str))
        return
    click.echo(f"{data_path}: {info['format']}, {recording.summary()}")
    click.echo(f"  units in the file: {recording.units} (poses are read in metres)")
    for name, body in info["bodies"].items():
        click.echo(
            f"  {name}: {100 * body['missing_fraction']:.1f} % missing, "
            f"moves over {1e3 * body['position_range_m']:.1f} mm"
        )
    extra = {k: v for k, v in recording.meta.items() if k != "format"}
    if extra:
        click.echo("  " + ", ".join(f"{k}: {v}" for k, v in extra.items()))


@cli.command()
@click.option(
    "--report",
    "report_path",
    required=True,
    type=click.Path(path_type=Path),
    help="report.json of kinid identify (or its output directory).",
)
@click.option(
    "--truth",
    "truth_path",
    required=True,
    type=click.Path(path_type=Path),
    help="truth.json of kinid simulate.",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def evaluate(report_path: Path, truth_path: Path, as_json: bool) -> None:
    """Axis (deg) and line (mm) errors of identified joints against a known truth."""
    from kinid.errors import DataError
    from kinid.tools.evaluate import compare_joints, summary

    if report_path.is_dir():
        report_path = report_path / "report.json"
    loaded = []
    for path in (report_path, truth_path):
        try:
            loaded.append(json.loads(path.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise DataError(f"cannot read JSON: {exc}", path=path) from exc
    errors = compare_joints(*loaded)
    total = summary(errors)
    if as_json:
        click.echo(json.dumps({"joints": errors, "summary": total}, indent=2))
        return
    width = max([len(n) for n in errors] + [5])
    click.echo(f"{'joint':<{width}}  side    frame            axis (deg)  line (mm)")
    for name, sides in errors.items():
        for side, entry in sides.items():
            if entry is None:
                continue
            axis = "-" if entry["axis_deg"] is None else f"{entry['axis_deg']:.4f}"
            click.echo(
                f"{name:<{width}}  {side:<6}  {entry['frame']:<15}  {axis:>10}  "
                f"{entry['line_mm']:>9.4f}"
            )
    if total["entries"] == 0:
        click.echo("no gauge-free entries in common (different frames or joint names?)")
        return
    axis_text = (
        ""
        if total["max_axis_deg"] is None
        else f"axis error max {total['max_axis_deg']:.4f}° mean {total['mean_axis_deg']:.4f}°, "
    )
    click.echo(
        f"{total['entries']} entries: {axis_text}line error max {total['max_line_mm']:.4f}"
        f" mm mean {total['mean_line_mm']:.4f} mm"
    )
