"""The `dlgjk` command line: `demo`, `check`-style path checking and `bench`."""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def _demo_path(robot, n_states: int = 800) -> np.ndarray:
    """A smooth working path of the front arms: LF and RF swing their shoulders
    and lifts through the shared workspace (other joints at rest). SI units."""
    t = np.linspace(0.0, 1.0, n_states)
    q = np.tile((robot.lower + robot.upper) / 2, (n_states, 1))
    j = robot.joint_index
    q[:, j("LF", "lift")] = 0.35 + 0.14 * np.sin(2 * np.pi * t)
    q[:, j("RF", "lift")] = 0.2 - 0.15 * np.sin(2 * np.pi * t + 0.6)
    q[:, j("LF", "shoulder")] = -1.2 * np.sin(3 * np.pi * t)
    q[:, j("RF", "shoulder")] = -1.2 * np.sin(3 * np.pi * t + 0.4)
    for arm in ("LS", "RS"):  # side arms swung outwards, away from the front arms
        q[:, j(arm, "shoulder")] = -1.2
    return np.clip(q, robot.lower, robot.upper)


def cmd_demo(args) -> int:
    from . import exact_check, load_robot

    robot = load_robot(args.robot)
    path = _demo_path(robot).astype(np.float32)
    print(
        f"robot {robot.name}: arms {', '.join(robot.arm_names)}; "
        f"pairs {', '.join('-'.join(p) for p in robot.pairs)}"
    )
    start = time.perf_counter()
    exact_check(robot, path)
    first = time.perf_counter() - start
    start = time.perf_counter()
    res = exact_check(robot, path)
    warm = time.perf_counter() - start
    hits = np.flatnonzero(res.collision)
    summary = {
        "states": len(path),
        "colliding_states": int(res.collision.sum()),
        "first_colliding_index": int(hits[0]) if len(hits) else None,
        "per_pair_colliding": {
            "-".join(p): int(res.pair_collision[:, i].sum()) for i, p in enumerate(robot.pairs)
        },
        "min_distance_m": float(res.distance.min()),
        "first_call_s": first,
        "steady_state_s": warm,
        "states_per_s": len(path) / warm,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"800-state working path of LF and RF, exact GJK check of all {len(robot.pairs)} pairs")
    print(
        f"  colliding states      {summary['colliding_states']} "
        f"(first at index {summary['first_colliding_index']})"
    )
    for k, v in summary["per_pair_colliding"].items():
        print(f"    {k:<8} {v} colliding states")
    print(f"  smallest distance     {summary['min_distance_m'] * 1000:.1f} mm")
    print(f"  first call            {first:.2f} s (includes JIT compilation)")
    print(f"  steady state          {warm * 1000:.1f} ms = {summary['states_per_s']:,.0f} states/s")
    return 0


def cmd_bench(args) -> int:
    from . import load_robot
    from .bench import bench_gjk, format_gjk

    robot = load_robot(args.robot)
    if args.what == "gjk":
        res = bench_gjk(
            robot, pair=tuple(args.pair.split("-")), queries=args.queries, states=args.states
        )
        print(json.dumps(res, indent=2) if args.json else format_gjk(res))
    return 0


def cmd_figure(args) -> int:
    from . import load_robot
    from .plotting import save_home_figure

    save_home_figure(load_robot(args.robot), args.out)
    print(f"wrote {args.out}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="dlgjk", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="check a planned 800-state path of four_arm")
    demo.add_argument("--robot", default="four_arm")
    demo.add_argument("--json", action="store_true", help="machine-readable output")
    demo.set_defaults(func=cmd_demo)
    bench = sub.add_parser("bench", help="benchmarks that print their figures")
    bench.add_argument("what", choices=["gjk"])
    bench.add_argument("--robot", default="four_arm")
    bench.add_argument("--pair", default="LF-RF")
    bench.add_argument("--queries", type=int, default=200_000)
    bench.add_argument("--states", type=int, default=131_072)
    bench.add_argument("--json", action="store_true", help="machine-readable output")
    bench.set_defaults(func=cmd_bench)
    figure = sub.add_parser("figure", help="draw the robot's colliders (front view) to PNG")
    figure.add_argument("--robot", default="four_arm")
    figure.add_argument("--out", default="docs/four_arm_home.png")
    figure.set_defaults(func=cmd_figure)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
