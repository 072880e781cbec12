"""The `dlgjk` entry point: the parser, assembled from one module per command, and the
one-line handling of errors and warnings.

Every command takes the robot options and the output options (`options.py`) from
fresh parent parsers, and uses the persistent compilation cache
(`compilation_cache.py`) unless told not to. Bad input ends in one line on stderr and
exit code 2 (`--debug` or `DLGJK_TRACEBACK=1` shows the traceback); warnings are one
line each. Any other exception is a bug of the package: one line, exit code 70
(`EX_SOFTWARE`).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import warnings

from .._version import __version__
from ..checking.backend import backend_info
from ..compilation_cache import enable_compilation_cache
from . import bench, check, dataset, demo, figure, robot, train, verify, view
from .options import parents

COMMANDS = (demo, bench, dataset, train, verify, check, view, figure, robot)
"""The command modules, in the order `dlgjk --help` lists them; each has
`add_parser(sub, parents)`, which sets the command's `func`."""
EXIT_INTERNAL_ERROR = 70
"""Exit code of an exception that is not bad input: a bug (sysexits' EX_SOFTWARE)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: `dlgjk CMD: error: ... (see dlgjk CMD --help)`."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _VersionAction(argparse.Action):
    """`dlgjk --version`: the package version and which GJK kernel checks run on."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):

        info = backend_info()
        kernel = f"native (C++, {info['threads']} threads)" if info["threads"] else "pure JAX"
        why = f"; {info['reason']}" if info["reason"] else ""
        print(f"dlgjk_jax {__version__}; GJK kernel: {kernel}; JAX on {info['jax_backend']}{why}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The `dlgjk` argument parser: one sub-command per module of `COMMANDS`."""
    parser = _Parser(prog="dlgjk", description="The `dlgjk` command line.")
    parser.add_argument(
        "--version", action=_VersionAction, help="the version and the GJK kernel in use"
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for command in COMMANDS:
        command.add_parser(sub, parents)
    return parser


def main(argv=None) -> int:
    """Run `dlgjk ARGV`; returns the exit code (0 ok, 1 failed check, 2 bad input,
    3 a path that collides or is not certified, or a model that misses its bound,
    70 an internal error)."""
    args = build_parser().parse_args(argv)
    debug = args.debug or bool(os.environ.get("DLGJK_TRACEBACK"))
    with warnings.catch_warnings():
        warnings.showwarning = functools.partial(_one_line_warning, args.command)
        try:
            if not args.no_compilation_cache:
                enable_compilation_cache()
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
