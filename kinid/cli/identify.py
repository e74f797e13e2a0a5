"""``kinid identify``: identify a model's joints from a recording, or resume an interrupted run."""

from __future__ import annotations

from pathlib import Path

import click

from kinid.cli.options import check_plugins, identify_config, parse_map
from kinid.cli.progress import Progress
from kinid.cli.resume import check_resume_options, given, stored_options

__all__ = ["identify"]


@click.command()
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
    help="Regularizer plugin: ae, ica, vae, smooth (joint angles smooth in time) or an installed "
    "one (kinid plugins).",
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
    help="Regularizer option, repeatable (smooth: time_scale=0.02 order=2 max_gap=0.1 "
    "window=16); unknown options are refused.",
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
    help="Epochs fitting only the encoder to the start geometry.",
)
@click.option(
    "--refit-epochs",
    type=click.IntRange(min=0),
    default=40,
    show_default=True,
    help="Epochs fitting only the encoder to the refined angles after the refinement.",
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
    "--threads",
    type=click.IntRange(min=1),
    default=None,
    help="torch CPU threads [default: $KINID_THREADS, else the cores this process may use].",
)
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
    from kinid.runs.checkpoint import Checkpointer
    from kinid.runs.inputs import file_digest, read_inputs
    from kinid.runs.layout import check_output_dir, resume_command
    from kinid.runs.outputs import next_run_dir, write_run
    from kinid.threads import configure_threads
    from kinid.tools.summary import summary_lines

    ctx = click.get_current_context()
    if opts["threads"] is not None:
        configure_threads(opts["threads"])
    if opts["resume"] is not None:
        checkpoint = Checkpointer.open(opts["resume"], every=given(ctx, "checkpoint_every"))
        check_resume_options(ctx, opts, checkpoint)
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
        config = identify_config(opts).resolved()
        config.validate()
        check_plugins(config)
        inputs = {
            "robot": str(opts["robot"]),
            "robot_abs": str(Path(opts["robot"]).resolve()),
            "data": str(opts["data"]),
            "data_abs": str(Path(opts["data"]).resolve()),
            "format": opts["data_format"],
            "allow_pickle": opts["allow_pickle"],
            "units": opts["units"],
            "mapping": parse_map(opts["mapping"]),
            "options": stored_options(opts),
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
    progress = Progress(config.train.epochs, quiet)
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
    files = (path.name for path in Path(out).iterdir())
    for line in summary_lines(run.report, run.timing["total"], out, files):
        click.echo(line)
