"""`exact_check` states/s on 131,072 uniform four_arm states, for comparing two versions
of the code in one sitting: run it alternately from two checkouts,
`DLGJK_COMPILATION_CACHE=0 PYTHONPATH=CHECKOUT python tools/ab_exact_check.py [--all-pairs]`
(default: LF-RF only)."""

import sys
import time

import numpy as np

from dlgjk_jax._src.checking.exact import exact_check
from dlgjk_jax._src.robots.io import load_robot

robot = load_robot("four_arm")
states = np.random.default_rng(0).uniform(*robot.sample_range, (131072, robot.n_joints))
states = states.astype(np.float32)
pairs = None if "--all-pairs" in sys.argv else [("LF", "RF")]
exact_check(robot, states[:16384], pairs=pairs)  # compile
times = []
for _ in range(2):
    start = time.perf_counter()
    exact_check(robot, states, pairs=pairs)
    times.append(time.perf_counter() - start)
print(f"{'all pairs' if pairs is None else 'LF-RF'}: {len(states) / min(times):,.0f} states/s")
