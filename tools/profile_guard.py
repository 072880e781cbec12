"""Where `Guard.allow`'s time goes, over 1,500 uniform four_arm commands in one process:
validation, the NumPy first level, and the exact step (one direct native call, or the
jitted GJK call without the native kernel) (docs/benchmarks.md,
`dlgjk bench guard`). Run: DLGJK_COMPILATION_CACHE=0 python tools/profile_guard.py"""

import time

import jax.numpy as jnp
import numpy as np

from dlgjk_jax._src.checking import state_check
from dlgjk_jax._src.checking.limits import invalid_values, wrap_continuous
from dlgjk_jax._src.learning.guard import Guard
from dlgjk_jax._src.robots.io import load_robot


def percentiles(f, commands) -> str:
    lat = []
    for q in commands:
        start = time.perf_counter()
        f(q)
        lat.append(time.perf_counter() - start)
    lat = np.array(lat) * 1e6
    return f"p50 {np.percentile(lat, 50):.0f} p99 {np.percentile(lat, 99):.0f} us"


robot = load_robot("four_arm")
guard = Guard.pretrained(robot)
commands = np.random.default_rng(0).uniform(robot.lower, robot.upper, (1500, robot.n_joints))
commands = commands.astype(np.float32)
for q in commands[:50]:
    guard.allow(q)
print("allow      ", percentiles(guard.allow, commands))
print(
    "validate   ", percentiles(lambda q: invalid_values(robot, wrap_continuous(robot, q)), commands)
)
print("first level", percentiles(guard._first, commands))
risky = [q for q in commands if guard._first(q).any()]
print("at risk", len(risky), "of", len(commands))
print("kernel     ", percentiles(lambda q: bool(guard._kernel(q, guard._first(q))), risky))
if not state_check.available():  # the jitted exact step: its dispatch without transfers
    q0, every = jnp.asarray(risky[0]), jnp.ones(len(robot.pairs), bool)
    print(
        "kernel, device args",
        percentiles(lambda q: guard._kernel(q0, every).block_until_ready(), risky),
    )
