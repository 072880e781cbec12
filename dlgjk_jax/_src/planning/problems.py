"""Planning problems with real work: two free states whose straight motion collides.

`swap_problems` draws the problems of `dlgjk bench plan` and of the planning
notebook: start and goal free for both our checker and an independent judge (any
object with `.collides(q)`, such as `dlgjk_jax.judges.reference_checker(robot)`),
their straight joint-space motion colliding for the judge over at least
`BLOCKED_FRACTION` of its dense samples, so that the arms must go around each other.
"""

from __future__ import annotations

import numpy as np

from ..checking.limits import robot_home
from ..checking.motions import motion_samples
from ..robots.types import Robot

BLOCKED_FRACTION = 0.3
"""A problem's straight motion collides (for the judge) over at least this fraction
of its samples: the arms must go around each other, not just step aside."""
SAMPLE_STEP = 1e-2
"""The judge samples a problem's straight motion every this much (rad or m, in the
joint that moves most)."""


def swap_problems(
    robot: Robot, reference, states, n: int, *, joints=None, seed: int = 0, tries: int = 20000
) -> list[tuple[np.ndarray, np.ndarray]]:
    """`n` (start, goal) pairs, each (n_joints,) float64 SI: both free for our `states`
    checker (`.free(q)`) and the `reference` judge, their straight motion colliding for
    the judge over at least `BLOCKED_FRACTION` of its samples. Only `joints` (indices;
    default all) are drawn, uniformly within the limits; the others stay mid-range.

    Raises:
      RuntimeError: no free state, or fewer than n problems, in `tries` draws.
    """
    rng = np.random.default_rng(seed)
    lower, upper = robot.sample_range
    planned = np.arange(robot.n_joints) if joints is None else np.asarray(joints)
    held = robot_home(robot, np.float64)

    def free_state():
        for _ in range(tries):
            q = held.copy()
            q[planned] = rng.uniform(lower[planned], upper[planned])
            if states.free(q) and not reference.collides(q):
                return q
        raise RuntimeError(f"no free state of {robot.name} in {tries} draws")

    out = []
    for _ in range(tries):
        a, b = free_state(), free_state()
        line = motion_samples(a, b, SAMPLE_STEP)
        if np.mean([reference.collides(q) for q in line]) >= BLOCKED_FRACTION:
            out.append((a, b))
            if len(out) == n:
                return out
    raise RuntimeError(f"found {len(out)} of {n} problems of {robot.name}")
