"""A differentiable collision cost for batches of paths, for trajectory optimisation.

`path_cost(robot, paths, margin)` scores (B, T, n_joints) candidate paths as TrajOpt
(Schulman et al., IJRR 33(9), 2014) and cuRobo (Sundaralingam et al., ICRA 2023) do:
a hinge max(0, margin - signed distance) on every checked collider pair at every
waypoint (`pair_distances.signed_distances`: negative inside, so its gradient pushes
colliding links apart, not only grazing ones), plus a squared hinge on the joint limits
and the squared length of the steps between waypoints (smoothness, as CHOMP's
finite-difference velocity cost, Ratliff et al., ICRA 2009). All terms are in SI units
(metres for the hinge, radians or metres for the joints); `jax.grad` and `jax.vmap`
pass through.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..robots.types import Robot
from .pair_distances import nearest_signed_distances, signed_distances

PATH_EPA_ITERATIONS = 8
"""EPA iterations of the cost's depths: the cost guides, it certifies nothing, and an EPA
stopped early gives a depth below the true one (its polytope lies inside the
Minkowski difference) whose gradient still points out. 8 close 2 in 3 brackets on
small hulls (`tests/test_signed_distance.py`'s pairs) at a quarter of 32's time."""
NEAREST_PAIRS = 32
"""Collider pairs the cost takes at each waypoint: the nearest by GJK's distance
(`pair_distances.nearest_signed_distances`). The hinge is the same as over every pair
wherever no more are within the margin; a robot with as few pairs takes them all
(four_arm: 27), and a whole Baxter (519) runs EPA on 32."""


class PathCost(NamedTuple):
    """The terms of `path_cost`, each (B,) for (B, T, n_joints) paths."""

    total: jax.Array
    """(B,) collision + limits_weight * limits + smoothness_weight * smoothness."""
    collision: jax.Array
    """(B,) metres: sum over waypoints and collider pairs of max(0, margin - sd) (the
    `nearest` pairs of each waypoint)."""
    limits: jax.Array
    """(B,) sum of squared excursions beyond the joint limits."""
    smoothness: jax.Array
    """(B,) sum of squared steps between consecutive waypoints."""
    clearance: jax.Array
    """(B,) metres: the least signed distance along each path (its waypoints; of the
    `nearest` pairs, so exact wherever no more than `nearest` pairs overlap)."""


def path_cost(
    robot: Robot,
    paths,
    margin: float = 0.01,
    *,
    pairs=None,
    limits_weight: float = 100.0,
    smoothness_weight: float = 1.0,
    epa_iterations: int = PATH_EPA_ITERATIONS,
    nearest: int | None = NEAREST_PAIRS,
) -> PathCost:
    """Collision, limit and smoothness cost of each of B paths.

    Args:
      robot: the robot (static).
      paths: (B, T, n_joints) waypoints, SI units (float32 or float64).
      margin: metres of clearance below which a pair costs (>= 0).
      pairs: arm pairs checked (default `robot.pairs`).
      limits_weight, smoothness_weight: weights of the limit and smoothness terms.
      epa_iterations: EPA's iteration bound (static; `PATH_EPA_ITERATIONS`).
      nearest: collider pairs per waypoint, nearest by GJK's distance (static;
        `NEAREST_PAIRS`); None: every pair.

    Returns:
      `PathCost`, each term (B,); `total` is differentiable in `paths`.

    Raises:
      ValueError: paths is not (B, T, n_joints), or margin is negative.
    """
    paths = jnp.asarray(paths)
    if paths.ndim != 3 or paths.shape[-1] != robot.n_joints:
        raise ValueError(
            f"path_cost: paths must have shape (B, T, {robot.n_joints}), got {paths.shape}"
        )
    if not margin >= 0:
        raise ValueError(f"path_cost: margin must be >= 0 metres, got {margin}")
    if nearest is None:
        found = signed_distances(robot, paths, pairs=pairs, epa_iterations=epa_iterations)
        sd = found.collider_pairs  # (B, T, K)
    else:
        sd, _ = nearest_signed_distances(
            robot, paths, nearest, pairs=pairs, epa_iterations=epa_iterations
        )  # (B, T, min(nearest, K))
    collision = jnp.sum(jax.nn.relu(margin - sd), (1, 2))
    lower, upper = (jnp.asarray(x, paths.dtype)[None, None] for x in (robot.lower, robot.upper))
    beyond = jax.nn.relu(paths - upper) + jax.nn.relu(lower - paths)
    limits = jnp.sum(beyond**2, (1, 2))
    smoothness = jnp.sum(jnp.diff(paths, axis=1) ** 2, (1, 2))
    total = collision + limits_weight * limits + smoothness_weight * smoothness
    return PathCost(total, collision, limits, smoothness, jnp.min(sd, (1, 2)))
