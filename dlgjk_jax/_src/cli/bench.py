"""`dlgjk bench BENCH`: one sub-command per benchmark, each with its own flags.

`add_bench` builds nested subparsers from `BENCHES`: every benchmark has its name, its
help, its flags and the function it runs (`set_defaults(func=...)`), which prints the
figures (text, or JSON with `--json`) and returns the exit code. No flag of one
benchmark reaches another, and no command rewrites its arguments.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Callable, NamedTuple

from ..bench.dlnet import bench_dlnet
from ..bench.gjk import bench_gjk
from ..bench.guard import bench_guard
from ..bench.load import bench_load
from ..bench.motions import bench_motions
from ..bench.paper import bench_paper
from ..bench.peers import bench_peers
from ..bench.soak import soak_guard
from ..bench.soak_report import plot_soak
from ..bench.trajopt import bench_trajopt
from ..bench.urdf import bench_urdf
from ..checking.loading import load_robot
from ..tools.plotting import plot_fig18
from .arg_types import non_negative, positive, positive_number, seconds
from .options import grid_robot_from_args, is_urdf_robot, pairs_arg, robot_from_args, urdf_options


def _print(res, args) -> None:
    """A benchmark's `BenchResult`: its JSON with `--json`, else its text."""
    print(json.dumps(res.to_json(), indent=2) if args.json else res.text())


def run_paper(args) -> int:

    robot = grid_robot_from_args(args, "bench paper times the shipped certified models")
    res = bench_paper(
        robot,
        pairs=pairs_arg(robot, args.pair or "all"),
        states=args.states,
        data_dir=args.data,
        progress=not args.no_progress,
    )
    if args.plot:
        plot = str(plot_fig18(res.fig18, robot, args.plot))
        res = dataclasses.replace(res, fig18={**res.fig18, "plot": plot})
    _print(res, args)
    return 1 if sum(r["verdict_mismatches"] for r in res.pairs.values()) else 0


def run_gjk(args) -> int:

    robot = robot_from_args(args)
    pair = robot.pairs[robot.pair_index(args.pair)] if args.pair else robot.pairs[0]
    _print(bench_gjk(robot, pair=pair, queries=args.queries, states=args.states), args)
    return 0


def run_dlnet(args) -> int:

    robot = grid_robot_from_args(args, "bench dlnet times the shipped certified models")
    _print(bench_dlnet(robot, pairs=pairs_arg(robot, args.pair or "all")), args)
    return 0


def run_guard(args) -> int:
    robot = grid_robot_from_args(args, "bench guard times the shipped certified models")
    if args.soak is None:
        _print(bench_guard(robot, commands=args.commands), args)
        return 0

    res = soak_guard(
        robot,
        args.soak,
        warmup_s=args.warmup,
        verdict_every=args.verdict_every,
        rt_priority=args.rt_priority,
        wait=args.wait,
    )
    if args.plot:
        res = dataclasses.replace(res, plot=str(plot_soak(res, args.plot)))
    _print(res, args)
    return 0 if res.passed else 1


def run_urdf(args) -> int:

    robot = robot_from_args(args)
    if robot.has_motor_grid:
        raise ValueError(f"robot {robot.name!r} has no URDF for Pinocchio to read")
    res = bench_urdf(
        robot, states=args.states, boundary=args.boundary, package_dirs=args.package_dir
    )
    _print(res, args)
    failed = res.verdict_mismatches or res.false_free or res.original_false_free
    failed = failed or res.boundary_false_free
    return 1 if failed or res.collides_verdict_differences else 0


def run_load(args) -> int:
    robot_from_args(args)  # bad robot options fail here, in one line
    options = urdf_options(args) if is_urdf_robot(args.robot) else {}
    _print(bench_load(args.robot, options, loads=args.loads), args)
    return 0


def run_motions(args) -> int:

    robot = robot_from_args(args)
    res = bench_motions(robot, motions=args.motions, package_dirs=args.package_dir)
    _print(res, args)
    return 1 if any(p["false_free"] for p in res.peers) else 0


def run_plan(args) -> int:
    from ..bench.plan import bench_plan
    from ..planning import planner_names

    if args.planner not in planner_names():
        raise ValueError(
            f"--planner {args.planner}: not an ompl.geometric planner of this OMPL; it has "
            f"{', '.join(planner_names())}"
        )
    names = _robot_names(args)
    options = urdf_options(args)
    specs = [
        {"robot": n, "options": options if is_urdf_robot(n) else {},
         "compilation_cache": not args.no_compilation_cache}
        for n in names
    ]  # fmt: skip
    res = bench_plan(
        specs,
        problems=args.problems,
        seeds=args.seeds,
        planner=args.planner,
        time_limit=args.time_limit,
    )
    _print(res, args)
    return 0


def _robot_names(args) -> list[str]:
    """`--robot`, or by default (`plan`'s and `trajopt`'s) both example robots; bad robot
    options fail here, in one line."""
    if args.robot is None:
        return list(BOTH_ROBOTS)
    robot_from_args(args)
    return [args.robot]


def run_trajopt(args) -> int:
    from ..planning import StateChecker  # noqa: F401  (OMPL: its extra named before any load)

    robots = [load_robot(n) for n in BOTH_ROBOTS] if args.robot is None else [robot_from_args(args)]
    res = bench_trajopt(robots, problems=args.problems, seeds=args.seeds,
                        time_limit=args.time_limit, progress=not args.no_progress)  # fmt: skip
    _print(res, args)
    return 0


def run_peers(args) -> int:
    robot = robot_from_args(args)
    urdf = None if args.urdf_robot == "none" else load_robot(args.urdf_robot)
    res = bench_peers(robot, states=args.states, threads=args.threads, urdf_robot=urdf,
                      motions=args.motions, mjx_states=args.mjx_states)  # fmt: skip
    _print(res, args)
    drake_false = (res.urdf or {}).get("drake_colliding_called_free") or 0
    return 0 if res.false_free == 0 and drake_false == 0 else 1


def _peers_flags(p) -> None:
    p.add_argument("--states", type=positive, default=2000, help="uniform states")
    p.add_argument("--threads", type=positive, default=2, help="the peers' thread pools")
    p.add_argument(
        "--urdf-robot",
        default="example:baxter",
        help="a URDF robot for Drake and Pinocchio ('none': skip them)",
    )
    p.add_argument("--motions", type=positive, default=200, help="motions for Drake's edges")
    p.add_argument(
        "--mjx-states", type=non_negative, default=4, help="MJX's batch of states (0: skip MJX)"
    )


def _paper_flags(p) -> None:
    p.add_argument("--pair", help="arm pair (default all)")
    p.add_argument(
        "--states",
        type=positive,
        help="uniform sample of grid states per pair (default: the whole grid)",
    )
    p.add_argument("--data", help="folder of DL-Train datasets (for the lookup table)")
    p.add_argument("--plot", help="folder for the Fig. 18 PNG")


def _dlnet_flags(p) -> None:
    p.add_argument("--pair", help="arm pair (default all)")


def _gjk_flags(p) -> None:
    p.add_argument("--pair", help="arm pair (default the first, LF-RF)")
    p.add_argument("--queries", type=positive, default=200_000, help="GJK queries")
    p.add_argument("--states", type=positive, default=131_072, help="exact_check states")


def _guard_flags(p) -> None:
    p.add_argument("--commands", type=positive, default=2000, help="commands per kind")
    p.add_argument(
        "--soak",
        type=seconds,
        metavar="SECONDS",
        help="a soak instead: 50 Hz commands along a moving path for SECONDS, bounds on "
        "missed deadlines, memory growth and verdicts (exit 1 if one fails)",
    )
    p.add_argument("--warmup", type=seconds, default=5.0, help="--soak: warm-up seconds")
    p.add_argument(
        "--verdict-every",
        type=positive,
        default=50,
        help="--soak: check every Nth command against exact_check (default 50)",
    )
    p.add_argument(
        "--rt-priority",
        type=positive,
        help="--soak: SCHED_FIFO priority (1-99) of the process's threads during the loop "
        "(root or CAP_SYS_NICE; default: the scheduling it was started with)",
    )
    p.add_argument(
        "--wait",
        choices=["sleep", "spin", "warm"],
        default="sleep",
        help="--soak: sleep between commands, busy-wait (a reserved real-time core), or "
        "sleep, then 2 ms before each release resend the previous command and busy-wait",
    )
    p.add_argument("--plot", help="--soak: folder for its PNG")


def _urdf_flags(p) -> None:
    p.add_argument("--states", type=positive, default=65_536, help="random states")
    p.add_argument(
        "--boundary",
        type=non_negative,
        default=200,
        help="states bisected to the checker's own boundary, for the true clearance there "
        "(default 200; 0: skip)",
    )


def _load_flags(p) -> None:
    p.add_argument("--loads", type=positive, default=3, help="loads from the cache")


def _motions_flags(p) -> None:
    p.add_argument("--motions", type=positive, default=4096, help="planner motions")


def _plan_flags(p) -> None:
    p.add_argument("--problems", type=positive, default=5, help="start/goal pairs per robot")
    p.add_argument("--seeds", type=positive, default=3, help="OMPL seeds per problem")
    p.add_argument("--time-limit", type=positive_number, default=30.0, help="seconds per plan")
    p.add_argument("--planner", default="RRTConnect", help="an ompl.geometric planner")


def _trajopt_flags(p) -> None:
    p.add_argument("--problems", type=positive, default=5, help="start/goal pairs")
    p.add_argument("--seeds", type=non_negative, default=15, help="noisy candidates per problem")
    p.add_argument(
        "--time-limit", type=positive_number, default=30.0, help="OMPL's seconds per plan"
    )


class Bench(NamedTuple):
    """One `dlgjk bench` sub-command."""

    name: str
    help: str
    flags: Callable
    run: Callable
    robot: str | None = "four_arm"
    """Its default `--robot` (None: the two example robots, `BOTH_ROBOTS`)."""


BOTH_ROBOTS = ("four_arm", "example:baxter")
"""The robots `bench plan` and `bench trajopt` run without `--robot`."""


BENCHES = (
    Bench("paper", "the paper's Tables 3-8 and Fig. 18, with baselines", _paper_flags, run_paper),
    Bench("gjk", "GJK queries and exact_check against coal", _gjk_flags, run_gjk),
    Bench("dlnet", "DLNet inference over the whole grid", _dlnet_flags, run_dlnet),
    Bench("guard", "latency of one Guard.allow command; --soak: 50 Hz", _guard_flags, run_guard),
    Bench(
        "urdf",
        "a URDF robot against Pinocchio + coal",
        _urdf_flags,
        run_urdf,
        robot="example:baxter",
    ),
    Bench(
        "load",
        "loading a robot in a fresh process: the first time and from the cache",
        _load_flags,
        run_load,
        robot="example:talos",
    ),
    Bench(
        "motions",
        "certified motion checks against discrete checking at OMPL's resolution",
        _motions_flags,
        run_motions,
    ),
    Bench(
        "plan",
        "OMPL planning with our checkers against a reference with discrete motions "
        "(four_arm and example:baxter, or --robot; the planning extra)",
        _plan_flags,
        run_plan,
        robot=None,
    ),
    Bench(
        "peers",
        "an MJCF robot against MuJoCo's C collision pipeline and MJX (the mujoco extra)",
        _peers_flags,
        run_peers,
        robot="robosuite:two_panda",
    ),
    Bench(
        "trajopt",
        "time to a certified path: optimize_paths against OMPL RRTConnect (planning extra)",
        _trajopt_flags,
        run_trajopt,
        robot=None,
    ),
)


def add_parser(sub, parents: Callable[[], list]) -> None:
    """`dlgjk bench BENCH [flags]` on the command parser's subparsers `sub`.

    `parents()` makes fresh parent parsers of the robot and output options for each
    benchmark (argparse shares a parent's actions with its children, so each
    benchmark's own `--robot` default needs its own copy)."""
    bench = sub.add_parser("bench", help="benchmarks that print their figures")
    benches = bench.add_subparsers(
        dest="what", required=True, metavar="BENCH", parser_class=type(bench)
    )
    for b in BENCHES:
        p = benches.add_parser(b.name, parents=parents(), help=b.help, description=b.help)
        b.flags(p)
        p.set_defaults(func=b.run, robot=b.robot)
