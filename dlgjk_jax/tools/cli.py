"""The `dlgjk` command line: the parser and the entry point.

Every command takes the same robot options (`robot_options.py`: `--robot`, `--arms`,
`--srdf`, `--package-dir`, `--self-collision`) and the same output options (`--json`,
`--no-progress`, `--debug`, `--no-compilation-cache`), from two parent parsers; every
command uses the persistent compilation cache (`compilation_cache.py`) unless told not
to. The commands themselves are in `commands.py`, `model_commands.py` (train, verify),
`check_command.py`, `bench_command.py` (`dlgjk bench BENCH`, one sub-command per
benchmark with its own flags) and `viewer.py` (view); the flags' types in
`arg_types.py`. Bad input ends in one line on stderr and exit
code 2 (`--debug` or `DLGJK_TRACEBACK=1` shows the traceback); warnings are one line each.
Any other exception is a bug of the package: one line, exit code 70 (`EX_SOFTWARE`).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import warnings

from ..compilation_cache import enable_compilation_cache
from . import bench_command, check_command, commands, model_commands, viewer
from .arg_types import integer_at_least, non_negative, positive, positive_number, rate, seconds
from .robot_options import robot_parser


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: `dlgjk CMD: error: ... (see dlgjk CMD --help)`."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def port(text: str) -> int:
    """An argparse type: a TCP port, 1 to 65535, or 0 for a free one the system picks."""
    value = integer_at_least(text, 0)
    if value > viewer.MAX_PORT:
        raise argparse.ArgumentTypeError(
            f"{value} is not a port (0 to {viewer.MAX_PORT}; 0: a free one)"
        )
    return value


def _output_options() -> argparse.ArgumentParser:
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("--json", action="store_true", help="machine-readable output")
    parent.add_argument("--no-progress", action="store_true", help="no progress bars")
    parent.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    parent.add_argument(
        "--no-compilation-cache",
        action="store_true",
        help="do not use the persistent XLA compilation cache (see dlgjk_jax.compilation_cache; "
        "or set DLGJK_COMPILATION_CACHE=0)",
    )
    return parent


def _add_dataset(sub, parents) -> None:
    data = sub.add_parser(
        "dataset", parents=parents, help="label every grid state of an arm pair (or a sample)"
    )
    data.add_argument("--pair", help="arm pair, e.g. LF-RF, or 'all' (default: the first)")
    data.add_argument("--out", default="datasets", help="output folder")
    data.add_argument("--space-col", action="store_true", help="the full four-joint grid")
    data.add_argument("--chunk-size", type=positive, default=65536, help="states per chunk")
    data.add_argument("--dtype", choices=["float32", "float16"], default="float32")
    data.add_argument(
        "--check-samples",
        type=non_negative,
        default=100_000,
        help="Space-Col states on which the DL-Train reduction is verified",
    )
    data.add_argument("--restart", action="store_true", help="discard a partial run")
    data.add_argument("--plot", action="store_true", help="write collision maps (PNG)")
    data.add_argument(
        "--distributed",
        action="store_true",
        help="share the chunks among the processes of a jax.distributed job: call "
        "jax.distributed.initialize() (Slurm, Open MPI... detected; see docs/distributed.md)",
    )
    data.add_argument(
        "--coordinator", metavar="HOST:PORT", help="process 0's address (implies --distributed)"
    )
    data.add_argument(
        "--num-processes", type=positive, help="processes of the job (implies --distributed)"
    )
    data.add_argument(
        "--process-id",
        type=non_negative,
        help="this process's index, 0 to N-1 (implies --distributed)",
    )
    data.add_argument("--samples", type=positive, default=1_000_000, help="URDF: sampled states")
    data.add_argument("--seed", type=int, default=0, help="URDF: sampling seed")
    data.set_defaults(func=commands.cmd_dataset)


def _add_train(sub, parents) -> None:
    from ..learning.sampled import SAMPLED_CONFIG, SAMPLED_STATES

    train = sub.add_parser(
        "train", parents=parents, help="train a pair's DLNet and select its threshold K"
    )
    train.add_argument("--pair", help="arm pair, or 'all' (default: the first)")
    train.add_argument("--data", default="datasets", help="folder of DL-Train datasets")
    train.add_argument("--out-dir", default="models", help="where the .dlnet file goes")
    train.add_argument("--mode", choices=["certified", "paper"], default="certified")
    sampled = ",".join(map(str, SAMPLED_CONFIG.hidden))
    train.add_argument("--hidden", help=f"hidden layer sizes (default 12,24,6; URDF {sampled})")
    train.add_argument("--epochs", type=positive, help=f"default 30 (URDF {SAMPLED_CONFIG.epochs})")
    train.add_argument("--batch-size", type=positive, help="default 1024")
    train.add_argument("--lr", type=positive_number, help="SGD learning rate (default 0.05)")
    train.add_argument(
        "--unsafe-weight", type=positive_number, help="loss weight of not-free states"
    )
    train.add_argument(
        "--hard-rounds", type=int, help="hard-example rounds (not-free states called free)"
    )
    train.add_argument(
        "--hard-weight", type=positive_number, help="weight of hard examples (default 30)"
    )
    train.add_argument("--seed", type=int, help="training seed (default 0)")
    train.add_argument(
        "--samples",
        type=non_negative,
        default=100_000,
        help="off-grid states checked by verification",
    )
    train.add_argument(
        "--max-false-free-rate",
        type=rate,
        help="URDF: exit 3 when the held-out 95%% bound on the false-'free' rate exceeds it "
        "(any held-out false 'free' always exits 3)",
    )
    for kind, n in SAMPLED_STATES.items():
        train.add_argument(
            f"--{kind}-states", type=positive, default=n, help=f"URDF (default {n:,})"
        )
    train.set_defaults(func=model_commands.cmd_train)


def _add_fixed(parser) -> None:
    """`--fixed NAME=VALUE` of the commands that read path files (`dlgjk check`, `view`)."""
    parser.add_argument(
        "--fixed",
        action="append",
        metavar="NAME=VALUE",
        help="pin a robot joint the file lacks to VALUE (SI units) or to its home "
        "(NAME=home) in every state; `--fixed home` pins every joint the file and its "
        "trajectory_start lack at home (mid-range); repeatable",
    )


def _add_view(sub, parents) -> None:
    view = sub.add_parser(
        "view",
        parents=parents,
        help="3D view of a path (or the robot's home) in the browser: colliders, nearest "
        "pairs, verdicts (needs the view extra: viser)",
    )
    view.add_argument(
        "path", nargs="?", help="a path file as `dlgjk check` reads it (CSV, ROS YAML / JSON)"
    )
    _add_fixed(view)
    view.add_argument("--demo", action="store_true", help="four_arm's 800-state demo path")
    view.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    view.add_argument(
        "--port", type=port, default=8080, help="port, 1 to 65535 (default 8080; 0: a free one)"
    )
    view.add_argument(
        "--duration",
        type=seconds,
        metavar="SECONDS",
        help="serve for SECONDS, then exit (default: until Ctrl-C)",
    )
    view.set_defaults(func=viewer.cmd_view)


class _VersionAction(argparse.Action):
    """`dlgjk --version`: the package version and which GJK kernel checks run on."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from .. import backend_info
        from .._version import __version__

        info = backend_info()
        kernel = f"native (C++, {info['threads']} threads)" if info["threads"] else "pure JAX"
        why = f"; {info['reason']}" if info["reason"] else ""
        print(f"dlgjk_jax {__version__}; GJK kernel: {kernel}; JAX on {info['jax_backend']}{why}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The `dlgjk` argument parser (one sub-command per job)."""
    parser = _Parser(prog="dlgjk", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--version", action=_VersionAction, help="the version and the GJK kernel in use"
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    both = [robot_parser(), _output_options()]
    demo = sub.add_parser("demo", parents=both, help="check a planned 800-state path of four_arm")
    demo.set_defaults(func=commands.cmd_demo)
    bench_command.add_bench(sub, lambda: [robot_parser(), _output_options()])
    _add_dataset(sub, both)
    _add_train(sub, both)
    verify = sub.add_parser(
        "verify", parents=both, help="re-check a model over the grid and off the grid"
    )
    verify.add_argument("--pair", default="LF-RF", help="arm pair, or 'all'")
    verify.add_argument("--model", help="model file (default: the shipped one)")
    verify.add_argument("--data", default="datasets", help="folder of DL-Train datasets")
    verify.add_argument("--samples", type=non_negative, default=100_000)
    verify.set_defaults(func=model_commands.cmd_verify)
    check = sub.add_parser(
        "check", parents=both, help="check a planned path: CSV or ROS trajectory (YAML, JSON)"
    )
    check.add_argument(
        "path",
        help="PATH.csv (header of joint names, one row per state) or PATH.yaml / .yml / "
        ".json (ROS JointTrajectory, MoveIt RobotTrajectory or DisplayTrajectory; SI units)",
    )
    check.add_argument("--motor-units", action="store_true", help="CSV: mm and degrees")
    _add_fixed(check)
    check.add_argument("--segments", action="store_true", help="certify between states")
    check.add_argument(
        "--exact", action="store_true", help="global GJK instead of DLGJK (always for URDF robots)"
    )
    check.add_argument("--on-invalid", choices=["raise", "collision"], default="raise")
    check.set_defaults(func=check_command.cmd_check)
    _add_view(sub, both)
    figure = sub.add_parser("figure", parents=both, help="draw the robot's colliders to PNG")
    figure.add_argument("--out", help="PNG file (default: ROBOT_home.png)")
    figure.set_defaults(func=commands.cmd_figure)
    robot = sub.add_parser(
        "robot",
        parents=both,
        help="list a robot's collision links: chain from the root, joint, arm",
    )
    robot.add_argument("file", nargs="?", help="a .urdf file (same as --robot FILE)")
    robot.set_defaults(func=commands.cmd_robot)
    return parser


EXIT_INTERNAL_ERROR = 70
"""Exit code of an exception that is not bad input: a bug (sysexits' EX_SOFTWARE)."""


def main(argv=None) -> int:
    """Run `dlgjk ARGV`; returns the exit code (0 ok, 1 failed check, 2 bad input,
    3 a path that collides or is not certified, or a model that misses its bound,
    70 an internal error)."""
    args = build_parser().parse_args(argv)
    if not args.no_compilation_cache:
        enable_compilation_cache()
    debug = args.debug or bool(os.environ.get("DLGJK_TRACEBACK"))
    with warnings.catch_warnings():
        warnings.showwarning = functools.partial(_one_line_warning, args.command)
        try:
            return args.func(args)
        except (ValueError, KeyError, OSError, ImportError) as err:  # bad input: one line
            if debug:
                raise
            message = str(err.args[0] if isinstance(err, KeyError) and err.args else err)
            lines = message.strip().splitlines() or [type(err).__name__]
            more = " (more with --debug)" if len(lines) > 1 else ""
            print(f"dlgjk {args.command}: error: {lines[0]}{more}", file=sys.stderr)
            return 2
        except Exception as err:  # a bug: still one line, and no verdict
            if debug:
                raise
            first = (str(err).strip().splitlines() or [""])[0]
            print(
                f"dlgjk {args.command}: internal error: {type(err).__name__}: {first} "
                f"(a bug; rerun with --debug for the traceback and report it)",
                file=sys.stderr,
            )
            return EXIT_INTERNAL_ERROR


def _one_line_warning(command, message, category, *_args, **_kwargs) -> None:
    print(f"dlgjk {command}: warning: {message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
