"""`plan()`'s first call in a fresh process with an empty compilation cache: how long the
solve takes against its `time_limit`, and the whole call (problem set-up and
compilation included). RRTstar uses all of its time, so the solve should end within
10 % of the limit.

    .venv/bin/python tools/first_plan.py [--robot four_arm] [--time-limit 1.0]

Each robot runs in two child processes: one picks a free start and goal by
`exact_check`, the other, with `DLGJK_CACHE_DIR` an empty folder, imports the package
and plans. Needs the planning extra (OMPL).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

PICK = """
import sys, numpy as np, dlgjk_jax
robot = dlgjk_jax.load_robot(sys.argv[1])
qs = np.random.default_rng(0).uniform(*robot.sample_range, (400, robot.n_joints))
free = qs[~dlgjk_jax.exact_check(robot, qs).collision][:2]
print(free.tolist())
"""
PLAN = """
import json, sys, time
import numpy as np
import dlgjk_jax
from dlgjk_jax._src.planning.ompl_problem import plan
robot = dlgjk_jax.load_robot(sys.argv[1])
start, goal = np.array(json.loads(sys.argv[2]))
t0 = time.perf_counter()
res = plan(robot, start, goal, planner="RRTstar", time_limit=float(sys.argv[3]), seed=1)
print(json.dumps({"solved": res.solved, "solve_s": res.time_s,
                  "plan_call_s": time.perf_counter() - t0}))
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", action="append", help="default: four_arm, example:baxter")
    parser.add_argument("--time-limit", type=float, default=1.0)
    args = parser.parse_args(argv)
    for robot in args.robot or ["four_arm", "example:baxter"]:
        states = subprocess.run([sys.executable, "-c", PICK, robot], capture_output=True,
                                text=True, check=True).stdout.strip()  # fmt: skip
        with tempfile.TemporaryDirectory() as cache:
            os.chmod(cache, 0o700)
            env = dict(os.environ, DLGJK_CACHE_DIR=cache)
            out = subprocess.run(
                [sys.executable, "-c", PLAN, robot, states, str(args.time_limit)],
                capture_output=True, text=True, check=True, env=env,
            ).stdout.strip().splitlines()[-1]  # fmt: skip
        res = json.loads(out)
        over = res["solve_s"] / args.time_limit - 1
        print(f"{robot}: time_limit {args.time_limit:g} s, solve {res['solve_s']:.3f} s "
              f"({over:+.1%}), whole plan() call {res['plan_call_s']:.2f} s, "
              f"solved {res['solved']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
