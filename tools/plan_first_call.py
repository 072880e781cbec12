"""How closely `plan()` keeps its time limit on its first call in a fresh process.

One child process draws a planning problem (`planning.problems.swap_problems`: a start
and a goal whose straight motion collides); a second, fresh process with an empty
compilation cache then calls `plan()` once and times the call. A planner that uses
its whole limit (RRTstar, the default here) shows the overrun: the call's wall time
against `time_limit`, and `PlanResult.time_s` (OMPL's solve alone).

    .venv/bin/python tools/plan_first_call.py [--robot four_arm] [--time-limit 5]
        [--planner RRTstar] [--arms NAME=PATTERN ...] [--json]

`--arms` names the arms of a URDF file given as `--robot`, as `dlgjk --arms` does (one
pattern per arm here).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

DRAW = """
import json, sys, numpy as np, dlgjk_jax
from dlgjk_jax.judges import reference_checker
from dlgjk_jax._src.planning.checkers import StateChecker
from dlgjk_jax._src.planning.problems import swap_problems
robot = dlgjk_jax.load_robot(sys.argv[1], arms=json.loads(sys.argv[3]))
((a, b),) = swap_problems(robot, reference_checker(robot), StateChecker(robot), 1, seed=1)
np.save(sys.argv[2], np.stack([a, b]))
"""

PLAN = """
import json, sys, time
t_start = time.perf_counter()
import numpy as np, dlgjk_jax
from dlgjk_jax.planning import plan
robot = dlgjk_jax.load_robot(sys.argv[1], arms=json.loads(sys.argv[5]))
a, b = np.load(sys.argv[2])
t0 = time.perf_counter()
res = plan(robot, a, b, seed=7, time_limit=float(sys.argv[3]), planner=sys.argv[4])
t1 = time.perf_counter()
print(json.dumps({"wall_s": t1 - t0, "time_s": res.time_s, "solved": res.solved,
                  "process_s": t1 - t_start}))
"""


def measure(robot: str, time_limit: float, planner: str, arms: dict | None = None) -> dict:
    """{"wall_s", "time_s", "solved", "process_s", "overrun"} of `plan()`'s first call
    in a fresh process with an empty cache (module docstring)."""
    with tempfile.TemporaryDirectory(prefix="dlgjk-plan-") as tmp:
        problem = str(pathlib.Path(tmp) / "problem.npy")
        arms_json = json.dumps(arms or None)
        subprocess.run([sys.executable, "-c", DRAW, robot, problem, arms_json], check=True)
        env = dict(os.environ, DLGJK_CACHE_DIR=str(pathlib.Path(tmp) / "cache"))
        out = subprocess.run(
            [sys.executable, "-c", PLAN, robot, problem, str(time_limit), planner, arms_json],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res.update(robot=robot, planner=planner, time_limit=time_limit)
    res["overrun"] = res["wall_s"] / time_limit - 1
    return res


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="four_arm")
    parser.add_argument("--time-limit", type=float, default=5.0)
    parser.add_argument("--planner", default="RRTstar")
    parser.add_argument("--arms", action="append", default=[], metavar="NAME=PATTERN",
                        help="an arm of a URDF robot (repeatable)")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    arms = dict(item.split("=", 1) for item in args.arms)
    res = measure(args.robot, args.time_limit, args.planner, arms)
    if args.json:
        print(json.dumps(res))
    else:
        print(
            f"plan({res['robot']}, planner={res['planner']}, time_limit={res['time_limit']:g})"
            f", first call in a fresh process, empty cache: {res['wall_s']:.2f} s "
            f"({res['overrun']:+.1%} of the limit); OMPL's solve {res['time_s']:.2f} s; "
            f"solved {res['solved']}; process start to result {res['process_s']:.1f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
