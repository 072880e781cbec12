"""What the colliders' vertex bound costs and buys on an example robot, in one sitting:
`exact_check` and `exact_collides` states/s, and the false alarms against Pinocchio +
coal on the original geometry, at each bound.

    .venv/bin/python tools/vertex_bound_ab.py [ROBOT] [STATES] [BOUND ...]

Defaults: baxter, 16,384 states, bounds 64 128 256. Needs the `robots` extra.
"""

import sys
import time

import numpy as np

import dlgjk_jax
from dlgjk_jax.judges import PinocchioReference

JUDGED = 2_000
"""States judged by the original geometry for the false alarms."""


def measure(name: str, states: int, bound: int) -> str:
    """One line of figures for the robot at one vertex bound."""
    start = time.perf_counter()
    robot = dlgjk_jax.load_robot(f"example:{name}", max_vertices=bound)
    load = time.perf_counter() - start
    q = np.random.default_rng(0).uniform(*robot.sample_range, (states, robot.n_joints))
    q32 = q.astype(np.float32)
    np.asarray(dlgjk_jax.exact_check(robot, q32[:1024]).collision)  # compiles
    np.asarray(dlgjk_jax.exact_collides(robot, q32[:1024]))
    check = _best(lambda: np.asarray(dlgjk_jax.exact_check(robot, q32).collision))
    collides = _best(lambda: np.asarray(dlgjk_jax.exact_collides(robot, q32)))
    ours = np.asarray(dlgjk_jax.exact_check(robot, q32[:JUDGED]).collision)
    hit = PinocchioReference(robot, geometry="original").collisions(q[:JUDGED]).any(1)
    widest = max(len(c.points) for c in robot.colliders)
    alarms = (ours & ~hit).sum() / max((~hit).sum(), 1)
    return (
        f"{name} bound {bound}: widest collider {widest}, load {load:.1f} s, exact_check "
        f"{states / check:,.0f}/s, exact_collides {states / collides:,.0f}/s, false free "
        f"{(hit & ~ours).sum()}, false alarms {alarms:.1%} of {(~hit).sum()} free"
    )


def _best(run) -> float:
    """The best of three wall times of `run()`, seconds."""
    times = []
    for _ in range(3):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


if __name__ == "__main__":
    args = sys.argv[1:]
    robot_name = args[0] if args else "baxter"
    n = int(args[1]) if len(args) > 1 else 16_384
    for vertex_bound in [int(b) for b in args[2:]] or [64, 128, 256]:
        print(measure(robot_name, n, vertex_bound), flush=True)
