"""`dlgjk bench trajopt`: batched trajectory optimisation against OMPL, to a certified path.

The problems are `bench plan`'s (`planning.problems.swap_problems`, NumPy seed 0):
start and goal free for our checker and the reference judge, their straight motion
colliding for the judge over at least 30 % of it. Each problem is solved, in one
process, by
- `optimize_paths`: the straight motion as waypoints (at most `STEP` rad or m apart,
  the same count for every problem of a robot, so one compilation serves them), with
  `seeds` noisy copies, until `check_paths(segments=True)` certifies one;
- OMPL's RRTConnect with our certified motion validator (`planning.plan`);
- the same, then OMPL's path simplifier (shortcutting), checked by the same validator.
Each reports the problems solved with a certified path and the median wall time to it
(a plan's solve and, for the second, its simplification; optimisation: the whole call).
The first optimisation (its compilation) is run and timed before the timed ones.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import platform
import time
from typing import Any

import numpy as np

from ..checking.optimize import optimize_paths
from ..checking.paths import check_paths
from ..robots.types import Robot
from .result import BenchResult

STEP = 0.05
"""Largest joint change between the optimiser's waypoints (rad or m)."""


@dataclasses.dataclass(frozen=True)
class TrajoptResult(BenchResult):
    """`bench_trajopt`'s figures, per robot (`robots`)."""

    machine: str
    problems: int
    seeds: int
    time_limit_s: float
    robots: list

    def text(self) -> str:
        return _text(self.to_json())


def _waypoints(pairs) -> int:
    """Waypoints per path: the most any problem needs at `STEP`."""
    return max(int(np.ceil(np.abs(g - s).max() / STEP)) + 1 for s, g in pairs)


def _optimised(robot: Robot, pairs, n: int, seeds: int, progress: bool) -> list[dict]:
    """Per problem: certified, seconds (the first call, compiling, is run before)."""
    from tqdm.auto import tqdm

    paths = [np.linspace(s, g, n).astype(np.float32) for s, g in pairs]
    optimize_paths(robot, paths[0], seeds=seeds, rounds=1)  # compile
    out = []
    desc = f"bench trajopt {robot.name} optimize_paths"
    for path in tqdm(paths, desc=desc, disable=not progress, unit="problem"):
        res = optimize_paths(robot, path, seeds=seeds)
        out.append({"certified": res.found, "seconds": res.seconds, "steps": res.steps})
    return out


def _planned(robot: Robot, pairs, states, time_limit: float, simplify: bool,
             progress: bool) -> list[dict]:  # fmt: skip
    """Per problem: OMPL RRTConnect with the certified validator, its path certified by
    `check_paths(segments=True)`, and the wall time of the plan call."""
    from tqdm.auto import tqdm

    from ..planning import plan
    from .plan import arm_joints

    out = []
    desc = f"bench trajopt {robot.name} RRTConnect{' + shortcutting' if simplify else ''}"
    for start, goal in tqdm(pairs, desc=desc, disable=not progress, unit="problem"):
        t0 = time.perf_counter()
        res = plan(robot, start, goal, seed=1, time_limit=time_limit, simplify=simplify,
                   states=states, joints=arm_joints(robot))  # fmt: skip
        seconds = time.perf_counter() - t0
        path = res.path
        certified = path is not None and bool(check_paths(robot, path[None], segments=True).free[0])
        out.append({"certified": certified, "seconds": seconds})
    return out


def _row(runs: list[dict]) -> dict:
    from .plan import _median

    done = [r for r in runs if r["certified"]]
    return {"solved": len(done), "median_time_s": _median([r["seconds"] for r in done])}


def bench_trajopt(robots, *, problems: int = 5, seeds: int = 15, time_limit: float = 30.0,
                  progress: bool = True):  # fmt: skip
    """Time to a certified path on `problems` swap problems per robot, by batched
    optimisation and by OMPL (module docstring).

    Args:
      robots: `Robot`s (their joints all planned, Baxter's arm joints only).
      problems: start/goal pairs per robot.
      seeds: `optimize_paths`' extra candidates per problem.
      time_limit: OMPL's seconds per plan.
      progress: a progress bar per method and robot (stderr).

    Returns:
      `TrajoptResult`, JSON-ready.

    Raises:
      ImportError: OMPL is not installed (the `planning` extra).
    """
    from ..planning import StateChecker  # OMPL (the planning extra): imported when run
    from ..planning.problems import swap_problems
    from .plan import _warm_up, arm_joints

    machine = f"{platform.processor() or platform.machine()}, {multiprocessing.cpu_count()} CPUs"
    from ..judges import reference_checker  # after OMPL's: its error names that extra first

    rows = []
    for robot in robots:
        states = StateChecker(robot)
        _warm_up(robot, states)
        reference = reference_checker(robot)
        pairs = swap_problems(robot, reference, states, problems, joints=arm_joints(robot))
        n = _waypoints(pairs)
        rows.append({
            "robot": robot.name,
            "waypoints": n,
            "optimize_paths": _row(_optimised(robot, pairs, n, seeds, progress)),
            "ompl_rrtconnect": _row(_planned(robot, pairs, states, time_limit, False, progress)),
            "ompl_rrtconnect_shortcut": _row(
                _planned(robot, pairs, states, time_limit, True, progress)
            ),
        })  # fmt: skip
    return TrajoptResult.from_figures(
        {
            "machine": machine,
            "problems": problems,
            "seeds": seeds,
            "time_limit_s": time_limit,
            "robots": rows,
        }  # fmt: skip
    )


def _text(res: dict[str, Any]) -> str:
    lines = [
        f"dlgjk bench trajopt -- {res['problems']} problem(s) per robot (straight motion "
        f"colliding over >= 30 %), {res['machine']}; a path counts once certified",
        f"  {'robot':<10} {'method':<38} {'solved':>7} {'median time':>12}",
    ]
    names = {
        "optimize_paths": f"optimize_paths ({res['seeds']} seeds + the line)",
        "ompl_rrtconnect": "OMPL RRTConnect, certified motions",
        "ompl_rrtconnect_shortcut": "OMPL RRTConnect + shortcutting",
    }
    for row in res["robots"]:
        for key, name in names.items():
            r = row[key]
            t = "-" if r["median_time_s"] is None else f"{r['median_time_s']:.2f} s"
            solved = f"{r['solved']}/{res['problems']}"
            lines.append(f"  {row['robot']:<10} {name:<38} {solved:>7} {t:>12}")
    return "\n".join(lines)
