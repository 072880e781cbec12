"""Static collider tables of a robot and their poses at a configuration.

Tables (padded vertex arrays, bounding spheres and capsules, collider index pairs per
arm pair) are NumPy data cached per (robot, pairs) and folded into compiled programs;
poses and the sphere-or-capsule distance bounds are traced JAX functions of one state
(vmapped by the callers).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry.capsule import fit_capsule
from ..geometry.pair_bounds import pair_bounds as bounds_of_pairs
from ..geometry.support import pose_points
from ..robots.kinematics import link_poses, robot_centre
from ..robots.types import Robot


@functools.lru_cache(maxsize=None)
def collider_tables(robot: Robot):
    """Static padded collider data.

    Returns:
      dict with `points` (n_col, n_max, 3) metres, padded by repeating the first
      vertex; `arm` (n_col,) and `link` (n_col,) indices; `center` (n_col, 3)
      vertex mean in the collider frame, metres; `radius` (n_col,) metres; `segment`
      (n_col, 2, 3) and `capsule_radius` (n_col,), a bounding capsule, metres.
    """
    n_max = max(len(c.points) for c in robot.colliders)
    points = np.stack(
        [
            np.concatenate([c.points, np.repeat(c.points[:1], n_max - len(c.points), 0)])
            for c in robot.colliders
        ]
    )
    center = np.stack([c.points.mean(0) for c in robot.colliders])
    radius = np.array(
        [
            np.linalg.norm(c.points - m, axis=1).max()
            for c, m in zip(robot.colliders, center, strict=True)
        ]
    )
    capsules = [fit_capsule(c.points) for c in robot.colliders]
    return {
        "points": points,
        "segment": np.stack([np.stack([p0, p1]) for p0, p1, _ in capsules]),
        "capsule_radius": np.array([r for _, _, r in capsules]),
        "arm": np.array([robot.arm_index(c.arm) for c in robot.colliders]),
        "link": np.array([c.link for c in robot.colliders]),
        "center": center,
        "radius": radius,
    }


GROUPED_TABLES = ("points", "center", "radius", "segment", "capsule_radius")
"""The `collider_tables` entries `geometry.grouped.grouped_check` takes, in its order."""


def grouped_tables(
    robot: Robot, colliders=None, dtype=jnp.float32
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """`grouped_check`'s static collider operands (`GROUPED_TABLES`: points, center,
    radius, segment, capsule_radius) as `dtype` arrays, for the colliders at indices
    `colliders` (default all, in `robot.colliders` order)."""
    tables = collider_tables(robot)
    rows = slice(None) if colliders is None else list(colliders)
    points, center, radius, segment, capsule_radius = (
        jnp.asarray(tables[name][rows], dtype) for name in GROUPED_TABLES
    )
    return points, center, radius, segment, capsule_radius


@functools.lru_cache(maxsize=None)
def pair_tables(robot: Robot, pairs: tuple[tuple[str, str], ...]):
    """Collider index pairs for the given arm pairs.

    Returns:
      (col_a, col_b, owner, groups): (K,) indices into `used_colliders(robot, pairs)`,
      (K,) index into `pairs`, and (n_pairs, max_group) the collider-pair indices of
      each arm pair, padded with K.
    """
    used = used_colliders(robot, pairs)
    position = {c: i for i, c in enumerate(used)}
    col_a, col_b, owner = [], [], []
    for p, (arm_a, arm_b) in enumerate(pairs):
        checked = robot.collider_pairs(arm_a, arm_b)
        if not checked:
            raise ValueError(
                f"robot {robot.name!r}: arm pair {arm_a}-{arm_b} has no collider pairs"
            )
        for ci, cj in checked:
            col_a.append(position[ci])
            col_b.append(position[cj])
            owner.append(p)
    owner = np.array(owner)
    size = max(int(np.sum(owner == p)) for p in range(len(pairs)))
    groups = np.full((len(pairs), size), len(owner))
    for p in range(len(pairs)):
        members = np.flatnonzero(owner == p)
        groups[p, : len(members)] = members
    return np.array(col_a), np.array(col_b), owner, groups


@functools.lru_cache(maxsize=None)
def used_colliders(robot: Robot, pairs: tuple[tuple[str, str], ...]) -> tuple[int, ...]:
    """Indices of the colliders on arms that appear in `pairs`."""
    arms = {a for p in pairs for a in p}
    return tuple(i for i, c in enumerate(robot.colliders) if c.arm in arms)


def collider_poses(
    robot: Robot,
    q: jax.Array,
    colliders: tuple[int, ...] | None = None,
    backend: str | None = "jax",
):
    """Rotations and translations of the colliders' links for one configuration.

    Only the links that carry the requested colliders (and their ancestors) are computed.
    The poses are taken relative to `kinematics.robot_centre` (T0 moved to the robot),
    so their float rounding does not grow with the robot's distance from T0's origin;
    every distance and verdict is that of the robot in T0.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values, SI units.
      colliders: static collider indices (default all).
      backend: `kinematics.link_poses`' backend: "jax" (default, differentiable),
        "native" or None.

    Returns:
      (rot, trans): (n_sel, 3, 3) and (n_sel, 3), link frame to T0 less
      `robot_centre(robot)` (metres), for the selected colliders in the given order.
    """
    tables = collider_tables(robot)
    colliders = tuple(range(len(robot.colliders))) if colliders is None else colliders
    links = [int(tables["link"][c]) for c in colliders]
    return link_poses(robot, q, links, shift=robot_centre(robot), backend=backend)


def collider_points(robot: Robot, colliders, dtype) -> jax.Array:
    """(n_sel, n_max, 3) the selected colliders' padded vertices in their link frames,
    metres, as a `dtype` array (the hull table `posed_gjk` and the posing take)."""
    return jnp.asarray(collider_tables(robot)["points"][list(colliders)], dtype)


def posed_colliders(robot: Robot, q: jax.Array, colliders: tuple[int, ...] | None = None):
    """World-frame collider vertices and bounding-sphere centres for one configuration.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values, SI units.
      colliders: static collider indices (default all).

    Returns:
      (points, centers): (n_sel, n_max, 3) and (n_sel, 3), metres in T0 less
      `robot_centre(robot)` (`collider_poses`), for the selected colliders in the
      given order.
    """
    tables = collider_tables(robot)
    colliders = tuple(range(len(robot.colliders))) if colliders is None else colliders
    rot, trans = collider_poses(robot, q, colliders)
    local = collider_points(robot, colliders, q.dtype)
    center = jnp.asarray(tables["center"][list(colliders)], q.dtype)
    return pose_points(local, rot, trans), pose_points(center[:, None], rot, trans)[:, 0]


def sphere_bounds(robot, pairs, q):
    """Posed colliders of one state and the sphere-or-capsule bounds of its collider pairs.

    Returns:
      (points, lower, upper): (n_used, n_max, 3) metres; (K,) lower and upper bounds
      on each collider pair's distance, metres (see the module docstring).
    """
    used = used_colliders(robot, pairs)
    rot, trans, lower, upper = pose_bounds(robot, pairs, q)
    return pose_points(collider_points(robot, used, q.dtype), rot, trans), lower, upper


def pose_bounds(robot, pairs, q):
    """(rot, trans, lower, upper): the used colliders' poses (see `collider_poses`) and
    bounds (K,) on the distances of the collider pairs of one state, metres: the
    larger of the sphere and capsule lower bounds, the centre distance above."""
    used = used_colliders(robot, pairs)
    col_a, col_b, _, _ = pair_tables(robot, pairs)
    rot, trans = collider_poses(robot, q, used)
    return (rot, trans) + pair_bounds(robot, used, rot, trans, col_a, col_b)


def pair_bounds(robot, colliders, rot, trans, col_a, col_b, backend="jax"):
    """(lower, upper), each (K,): bounds on the distances of collider pairs of one
    state, metres: the larger of the sphere and capsule lower bounds, the centre
    distance above (`geometry.pair_bounds`, from the static tables of `colliders`).

    Args:
      robot: the robot (static).
      colliders: static collider indices that `rot`, `trans`, `col_a`, `col_b` refer to.
      rot, trans: (n_sel, 3, 3) and (n_sel, 3) poses of those colliders.
      col_a, col_b: (K,) int, positions in `colliders` (may be traced).
      backend: "jax" (the reference, default), "native" or None, as
        `geometry.pair_bounds.pair_bounds`.
    """
    used = list(colliders)
    tables = collider_tables(robot)
    dtype = trans.dtype
    return bounds_of_pairs(
        jnp.asarray(tables["center"][used], dtype),
        jnp.asarray(tables["radius"][used], dtype),
        jnp.asarray(tables["segment"][used], dtype),
        jnp.asarray(tables["capsule_radius"][used], dtype),
        rot,
        trans,
        col_a,
        col_b,
        backend=backend,
    )
