"""The options of ``kinid identify`` (its command module keeps the logic)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import click

__all__ = ["identify_options"]

_OPTIONS = (
    click.option(
        "--robot",
        "robot",
        type=click.Path(path_type=Path),
        help="Starting model: URDF (.urdf), MJCF (.xml, .mjcf) or xacro (.urdf.xacro, .xacro, with "
        "--xacro-arg, --package).  [required]",
    ),
    click.option(
        "--data",
        "data",
        type=click.Path(path_type=Path),
        help="Recording: .npz, .csv, .c3d, .trc, a ROS bag (.bag, a ROS 2 bag directory or its "
        ".db3/.mcap), ... (kinid plugins lists the formats).  [required]",
    ),
    click.option(
        "--reg",
        default="ae",
        show_default=True,
        help="Regularizer plugin: ae, ica, vae, smooth (joint angles smooth in time) or an "
        "installed one (kinid plugins).",
    ),
    click.option(
        "--encoder",
        default="mlp",
        show_default=True,
        help="Encoder plugin: mlp (neural IK), direct (per-frame angles) or an installed one.",
    ),
    click.option(
        "--out",
        "out",
        type=click.Path(path_type=Path),
        default=None,
        help="Output directory [default: kinid-runs/<data name>-NNN].",
    ),
    click.option("--force", is_flag=True, help="Replace a non-empty --out directory."),
    click.option(
        "--epochs",
        type=click.IntRange(min=0),
        default=None,
        help="Autoencoder epochs [default: 20 before the refinement, 300 with --no-refine].",
    ),
    click.option(
        "--plateau-patience",
        type=click.IntRange(min=0),
        default=None,
        help="Stop the autoencoder after this many evaluations without a 1 % gain in validation "
        "loss (0: never) [default: 5 before the refinement, 0 with --no-refine].",
    ),
    click.option(
        "--time-budget",
        type=click.FloatRange(min=0, min_open=True),
        default=None,
        help="Stop training after this many seconds (the LR schedule follows it).",
    ),
    click.option("--seed", type=int, default=0, show_default=True),
    click.option("--device", default="cpu", show_default=True, help="cpu or cuda (cuda:N)."),
    click.option(
        "--val-fraction",
        type=click.FloatRange(0, 1, max_open=True),
        default=0.1,
        show_default=True,
        help="Share of frames (the last in time) held out.",
    ),
    click.option(
        "--reg-weight",
        type=click.FloatRange(min=0),
        default=None,
        help="Regularizer weight [default: the plugin's].",
    ),
    click.option(
        "-E",
        "--encoder-option",
        "encoder_options",
        multiple=True,
        metavar="KEY=VALUE",
        help="Encoder option, repeatable (mlp: hidden=256,256,128,64 input=tree|relative|world "
        "scope=subtree|local|all normalize=true activation=leaky_relu precision=float32; "
        "direct: ik_iterations=50).",
    ),
    click.option(
        "-R",
        "--reg-option",
        "reg_options",
        multiple=True,
        metavar="KEY=VALUE",
        help="Regularizer option, repeatable (smooth: time_scale=0.02 order=2 max_gap=0.1 "
        "window=16); unknown options are refused.",
    ),
    click.option("--batch-size", type=click.IntRange(min=1), default=256, show_default=True),
    click.option(
        "--lr",
        type=click.FloatRange(min=0, min_open=True),
        default=1e-3,
        show_default=True,
        help="Encoder learning rate.",
    ),
    click.option(
        "--geometry-lr",
        type=click.FloatRange(min=0, min_open=True),
        default=1e-3,
        show_default=True,
        help="Geometry learning rate.",
    ),
    click.option(
        "--pos-scale-mm",
        type=click.FloatRange(min=0, min_open=True),
        default=1.0,
        show_default=True,
        help="Loss weighting: this position error ...",
    ),
    click.option(
        "--rot-scale-deg",
        type=click.FloatRange(min=0, min_open=True),
        default=0.25,
        show_default=True,
        help="... weighs as much as this rotation error.",
    ),
    click.option(
        "--init",
        type=click.Choice(["auto", "file", "functional"]),
        default="auto",
        show_default=True,
        help="Starting geometry: the file's, or (functional) the hinges between tracked bodies on "
        "the data's functional axes and pivots and the trackers from a reference frame (auto: "
        "functional when the root segment is tracked).",
    ),
    click.option(
        "--refine/--no-refine",
        default=True,
        show_default=True,
        help="Levenberg-Marquardt refinement of geometry and angles after the autoencoder, with "
        "standard errors and identifiability per joint.",
    ),
    click.option(
        "--warmup-epochs",
        type=click.IntRange(min=0),
        default=None,
        help="Epochs fitting only the encoder to the start geometry [default: 10 before the "
        "refinement, 20 with --no-refine].",
    ),
    click.option(
        "--refit-epochs",
        type=click.IntRange(min=0),
        default=40,
        show_default=True,
        help="Epochs fitting only the encoder to the refined angles after the refinement.",
    ),
    click.option(
        "--refine-iterations",
        type=click.IntRange(min=1),
        default=100,
        show_default=True,
        help="Most Levenberg-Marquardt iterations (it stops earlier on convergence).",
    ),
    click.option(
        "--refine-frames",
        type=click.IntRange(min=1),
        default=5000,
        show_default=True,
        help="Most training frames (evenly spaced) the refinement uses.",
    ),
    click.option(
        "--robust/--no-robust",
        default=True,
        show_default=True,
        help="Refinement with Huber weights and outlier frames left out (else plain least "
        "squares).",
    ),
    click.option(
        "--explore/--no-explore",
        default=True,
        show_default=True,
        help="Restart the refinement from the other functional starts of tracked pairs with "
        "several hinges (which hinge gets the data's axis, and its sense); keep the lowest cost.",
    ),
    click.option(
        "--reading-scale/--no-reading-scale",
        default=False,
        show_default=True,
        help="With joint readings, learn a scale of each reading besides its offset "
        "(q = scale * reading + offset); the scale cannot be folded into a URDF/MJCF.",
    ),
    click.option(
        "--time-offset",
        type=click.Choice(["auto", "on", "off"]),
        default="auto",
        show_default=True,
        help="Estimate the time offset of each stream of joint readings to the instrument "
        "(auto: when the readings move smoothly while the instrument records).",
    ),
    click.option(
        "--learn",
        default=None,
        metavar="GROUPS",
        help="Comma-separated parameter groups to learn [default: all but body_transforms].",
    ),
    click.option(
        "--map",
        "mapping",
        multiple=True,
        metavar="DATA=MODEL",
        help='Rename data bodies (and joint readings) to model names, e.g. --map "ZF DP=ZF_DIP" '
        "(repeatable).",
    ),
    click.option(
        "--units",
        type=click.Choice(["m", "cm", "mm"]),
        default=None,
        help="Length unit of the data [default: from the file, else m].",
    ),
    click.option(
        "--format", "data_format", default=None, help="Data format [default: by extension]."
    ),
    click.option(
        "--allow-pickle", is_flag=True, help="Allow a pickled .npy (runs code: trusted files only)."
    ),
    click.option("-q", "--quiet", is_flag=True, help="No progress bar or summary."),
    click.option(
        "--threads",
        type=click.IntRange(min=1),
        default=None,
        help="torch CPU threads [default: $KINID_THREADS, else 1: kinid's small operations gain "
        "nothing from more].",
    ),
    click.option(
        "--resume",
        "resume",
        type=click.Path(path_type=Path),
        default=None,
        metavar="DIR",
        help="Continue the interrupted run in DIR from its checkpoint (its options are stored "
        "there; others given must agree).",
    ),
    click.option(
        "--checkpoint-every",
        type=click.FloatRange(min=0),
        default=30.0,
        hidden=True,
        help="Seconds between checkpoints inside training (0: every epoch).",
    ),
)


def identify_options(command: Callable) -> Callable:
    """Add the ``identify`` command's options to ``command`` (in the order ``--help`` lists)."""
    from kinid.cli.model_options import model_file_options

    for option in reversed(_OPTIONS[1:]):
        command = option(command)
    return _OPTIONS[0](model_file_options(keep=True)(command))
