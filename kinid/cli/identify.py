"""``kinid identify``: identify a model's joints from a recording, or resume an interrupted run."""

from __future__ import annotations

from pathlib import Path

import click

from kinid.cli.identify_options import identify_options
from kinid.cli.options import check_plugins, identify_config, parse_map
from kinid.cli.progress import Progress
from kinid.cli.resume import check_resume_options, given, stored_options

__all__ = ["identify"]


@click.command()
@identify_options
def identify(**opts) -> None:
    """Identify joint axes, positions and tracker offsets of --robot from --data.

    The run checkpoints into its output directory after every stage and every 30 s of training;
    a killed or interrupted run continues with --resume DIR and ends as it would have.
    """
    from kinid.cli.model_options import parse_packages, parse_xacro_args
    from kinid.identify.run import identify as run_identify
    from kinid.runs.checkpoint import Checkpointer
    from kinid.runs.inputs import input_digest, model_digest, read_inputs
    from kinid.runs.layout import check_output_dir, resume_command
    from kinid.runs.outputs import next_run_dir, write_run
    from kinid.threads import configure_threads
    from kinid.tools.figure_worker import FigureWorker
    from kinid.tools.summary import summary_lines

    ctx = click.get_current_context()
    if opts["threads"] is not None:
        configure_threads(opts["threads"])
    # draws the figures on another core: started now, it is warm when the run ends
    figures = ctx.with_resource(FigureWorker())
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
        check_output_dir(out, opts["force"], inputs=(opts["robot"], opts["data"]))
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
            "xacro_args": parse_xacro_args(opts["xacro_args"]),
            "packages": parse_packages(opts["packages"]),
            "options": stored_options(opts),
        }
        model, recording = read_inputs(inputs, check=False)
        inputs["digests"] = {
            "robot": model_digest(model, inputs["robot_abs"]),
            "data": input_digest(inputs["data_abs"]),
        }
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
                stage_progress=progress.started,
            )
            progress.started("writing outputs")
            warnings = write_run(run, out, figures=figures)
        finally:
            progress.finish()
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
