"""The path of `dlgjk bench guard --soak`: commands along smooth random motions through
the joint space, free space mostly, near contact and now and then into collision."""

from __future__ import annotations

import numpy as np

from ..checking.exact import exact_check
from ..robots.types import Robot

PERIOD_S = 0.02
"""The control period of the paper's 50 Hz mode (s)."""
REVOLUTE_SPEED = 0.5
"""Velocity limit of a revolute joint along the soak path (rad/s)."""
PRISMATIC_SPEED = 0.2
"""Velocity limit of a prismatic joint along the soak path (m/s)."""


def soak_path(
    robot: Robot,
    seconds: float,
    *,
    seed: int = 0,
    rate_hz: float = 1 / PERIOD_S,
    colliding_share: float = 0.25,
) -> np.ndarray:
    """Commands along a smooth random path, sampled at `rate_hz`.

    Waypoints are uniform inside the joint limits (`robot.sample_range`), a share
    `colliding_share` of them drawn among colliding states and the rest among free
    ones (`exact_check` sorts the candidates), so the path moves mostly through free
    space, passes close to contact and now and then into collision. Between two
    waypoints every joint follows the cubic `3 s^2 - 2 s^3` (zero velocity at both
    ends, peak velocity 1.5 x mean); the segment lasts as long as the joint that moves
    furthest relative to its velocity limit needs (`REVOLUTE_SPEED`,
    `PRISMATIC_SPEED`), at least 0.2 s. Continuous joints move within [-pi, pi].

    Args:
      robot: the robot.
      seconds: length of the path (s).
      seed: waypoint seed.
      rate_hz: commands per second.
      colliding_share: probability that a waypoint collides (0: all free).

    Returns:
      (n, n_joints) float32 commands, SI units, n = round(seconds * rate_hz); every
      command within the float32 limits.
    """
    rng = np.random.default_rng(seed)
    lower, upper = robot.sample_range
    speed = np.where(robot.is_prismatic, PRISMATIC_SPEED, REVOLUTE_SPEED)
    n = int(round(seconds * rate_hz))
    if n == 0:
        return np.zeros((0, robot.n_joints), np.float32)
    pools = {True: [], False: []}

    def waypoint() -> np.ndarray:
        kind = bool(rng.random() < colliding_share)
        while not pools[kind]:  # 1024 candidates at a time, sorted by the exact checker
            cand = rng.uniform(lower, upper, (1024, robot.n_joints)).astype(np.float32)
            hit = exact_check(robot, cand).collision
            for c, h in zip(cand.astype(np.float64), hit, strict=True):
                pools[bool(h)].append(c)
        return pools[kind].pop()

    t = np.arange(n) / rate_hz
    knots, points = [0.0], [waypoint()]
    while knots[-1] <= t[-1]:
        nxt = waypoint()
        knots.append(knots[-1] + max(0.2, float(np.max(1.5 * np.abs(nxt - points[-1]) / speed))))
        points.append(nxt)
    knots, points = np.array(knots), np.array(points)
    seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
    s = ((t - knots[seg]) / (knots[seg + 1] - knots[seg]))[:, None]
    q = points[seg] + (points[seg + 1] - points[seg]) * (3 * s**2 - 2 * s**3)
    # float32 rounding must not push a command past a limit: keep it in float32 limits
    lo32 = np.nextafter(lower.astype(np.float32), np.float32(np.inf))
    hi32 = np.nextafter(upper.astype(np.float32), np.float32(-np.inf))
    return np.clip(q.astype(np.float32), lo32, hi32)
