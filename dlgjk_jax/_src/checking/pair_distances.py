"""Every checked collider pair at one configuration: distances, bounds, witness points.

The call that Pinocchio's `computeDistances` (over a GeometryModel's collision pairs)
and coal's `DistanceResult` offer, for our colliders: `collider_pair_distances(robot,
q)` runs GJK on every collider pair of the checked arm pairs (no broadphase) and
returns, per pair, the distance estimate, the certified lower bound, the verdict by
the package's one safety rule (`exact.certified_free`, and q within its limits) and
the witness points in T0. `collider_pair_table` names the pairs. `check_state`
reduces these to arm pairs; `dlgjk view` draws them.

`signed_distances(robot, q)` gives the same pairs' signed distances (negative inside,
`geometry.signed_distance`) and their minimum per arm pair, over any leading batch axes:
the collision cost of trajectory optimisation.

Traceable and differentiable through `distance` (GJK's recomputation from the
inputs), for one configuration; `jax.vmap` batches it. For batches of verdicts,
`exact_check` is faster (it skips pairs its bounds certify).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry import epa, grouped
from ..geometry.gjk_distance import DEFAULT_ITERATIONS
from ..geometry.posed import posed_gjk
from ..geometry.signed_distance import signed_distance
from ..robots.kinematics import robot_centre
from ..robots.types import Robot, joint_dtype
from .colliders import collider_points, collider_poses, pair_tables, posed_colliders, used_colliders
from .limits import within_limits


def free_tolerance(dtype) -> float:
    """Certified clearance (m) below which a pair counts as colliding: 1e-5 m in
    float32, 1e-9 m in float64 (float rounding of metre-scale support points)."""
    return 1e-5 if jnp.dtype(dtype) == jnp.float32 else 1e-9


def certified_free(converged, lower_bound, dtype):
    """The safety rule for collider pairs: (...) bool, free only where GJK converged and
    its certified distance lower bound (m, same shape) exceeds `free_tolerance(dtype)`
    (`geometry.grouped.certified_free`). Traceable; everything else (overlap, touching,
    non-convergence, NaN) collides."""
    return grouped.certified_free(converged, lower_bound, free_tolerance(dtype))


class ColliderPairDistances(NamedTuple):
    """Per checked collider pair (K of them, `collider_pair_table` order), at one
    configuration (more leading axes under `jax.vmap`)."""

    distance: jax.Array
    """(K,) GJK's distance estimate, metres (0 when overlapping)."""
    lower_bound: jax.Array
    """(K,) certified lower bound on the distance, metres."""
    converged: jax.Array
    """(K,) bool, GJK converged."""
    collision: jax.Array
    """(K,) bool, the pair is not certified free, or q is outside its limits."""
    point_a: jax.Array
    """(K, 3) witness point on the first collider, metres in T0."""
    point_b: jax.Array
    """(K, 3) witness point on the second collider, metres in T0."""


def collider_pair_table(robot: Robot, pairs=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(collider_a, collider_b, arm_pair): (K,) int indices into `robot.colliders`
    and into the checked arm pairs (`robot.select_pairs(pairs)`), in the order of
    `collider_pair_distances`' results."""
    pairs = robot.select_pairs(pairs)
    col_a, col_b, owner, _ = pair_tables(robot, pairs)
    used = np.asarray(used_colliders(robot, pairs))
    return used[col_a], used[col_b], np.asarray(owner)


def collider_pair_distances(
    robot: Robot, q, *, pairs=None, iterations: int = DEFAULT_ITERATIONS
) -> ColliderPairDistances:
    """GJK on every collider pair of the checked arm pairs at one configuration.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values, SI units (integers are read as float32).
      pairs: arm pairs to check (default `robot.pairs`).
      iterations: GJK iteration bound (static).

    Returns:
      `ColliderPairDistances`, (K,) per collider pair (`collider_pair_table`).

    Raises:
      ValueError: q is not one configuration of shape (n_joints,), or not real.
    """
    q = one_configuration(robot, q, "collider_pair_distances", "jax.vmap")
    return pair_kernel(robot, q, pairs=robot.select_pairs(pairs), iterations=iterations)


def one_configuration(robot: Robot, q, who: str, batches: str) -> jax.Array:
    """q as one (n_joints,) real configuration (`joint_dtype`), the input rule of the
    one-state kernels; ValueError naming `who` and what to use for `batches`."""
    q = jnp.asarray(q)
    q = q.astype(joint_dtype(q.dtype))
    if q.shape != (robot.n_joints,):
        raise ValueError(
            f"{who} checks one configuration: q must have shape ({robot.n_joints},), "
            f"got {q.shape}; use {batches} for batches"
        )
    return q


@functools.partial(jax.jit, static_argnames=("robot", "pairs", "iterations"))
def pair_kernel(robot: Robot, q, *, pairs, iterations) -> ColliderPairDistances:
    """`collider_pair_distances` for a validated (n_joints,) q and canonical `pairs`,
    jitted (called eagerly it compiles once per robot, pairs and dtype; inside a
    user's jit it is inlined): `posed_gjk` on the colliders' hull table and link poses
    (the native kernel on CPU, the pure-JAX one elsewhere), the witness points from
    its final faces' vertices and weights."""
    col_a, col_b, _, _ = pair_tables(robot, pairs)
    used = used_colliders(robot, pairs)
    rot, trans = collider_poses(robot, q, used)
    table = collider_points(robot, used, q.dtype)
    a, b = jnp.asarray(col_a, jnp.int32), jnp.asarray(col_b, jnp.int32)
    res = posed_gjk(table, a, rot, trans, b, rot, trans, None, a, b, iterations=iterations)
    collide = ~certified_free(res.converged, res.lower_bound, q.dtype)
    back = jnp.asarray(robot_centre(robot), q.dtype)  # posed relative to it: back to T0
    return ColliderPairDistances(
        distance=res.distance,
        lower_bound=res.lower_bound,
        converged=res.converged,
        collision=collide | ~within_limits(robot, q),
        point_a=_witness(table, a, rot, trans, res.ia, res.lam) + back[None],
        point_b=_witness(table, b, rot, trans, res.ib, res.lam) + back[None],
    )


def _witness(table, col, rot, trans, index, lam):
    """(K, 3) the nearest points of K posed colliders: the `lam`-weighted (K, 4) final
    face vertices `index` of `table[col]` (C, V, 3), posed by `rot[col]`, `trans[col]`."""
    local = table[col[:, None], index]  # (K, 4, 3)
    posed = jnp.einsum("kij,kvj->kvi", rot[col], local) + trans[col][:, None]
    return jnp.einsum("kv,kvi->ki", lam, posed)


class SignedDistances(NamedTuple):
    """Signed distances of the checked collider pairs (K, `collider_pair_table` order)
    and of the arm pairs (P, `robot.select_pairs(pairs)` order), for q of shape
    (..., n_joints)."""

    collider_pairs: jax.Array
    """(..., K) metres: positive where separation is certified, else minus the
    penetration depth."""
    arm_pairs: jax.Array
    """(..., P) metres: the least of each arm pair's collider pairs."""
    converged: jax.Array
    """(..., K) bool: GJK converged (apart) or EPA's bracket closed (inside)."""
    point_a: jax.Array
    """(..., K, 3) witness point on the first collider, metres in T0."""
    point_b: jax.Array
    """(..., K, 3) witness point on the second collider, metres in T0."""


def signed_distances(
    robot: Robot,
    q,
    *,
    pairs=None,
    iterations: int = DEFAULT_ITERATIONS,
    epa_iterations: int = epa.DEFAULT_ITERATIONS,
) -> SignedDistances:
    """Signed distance of every checked collider pair, for configurations q.

    Args:
      robot: the robot (static).
      q: (..., n_joints) joint values, SI units (integers are read as float32).
      pairs: arm pairs (default `robot.pairs`).
      iterations, epa_iterations: GJK's and EPA's iteration bounds (static).

    Returns:
      `SignedDistances`; differentiable in q (`jax.grad` of a sum of them is finite
      everywhere). The joint limits are not applied: a cost adds its own limit term.

    Raises:
      ValueError: q's last axis is not n_joints, or q is not real.
    """
    q = jnp.asarray(q)
    q = q.astype(joint_dtype(q.dtype))
    if q.ndim < 1 or q.shape[-1] != robot.n_joints:
        raise ValueError(
            f"signed_distances: q must have shape (..., {robot.n_joints}), got {q.shape}"
        )
    flat = q.reshape(-1, robot.n_joints)
    kernel = functools.partial(
        signed_kernel, robot, pairs=robot.select_pairs(pairs), iterations=iterations,
        epa_iterations=epa_iterations,
    )  # fmt: skip
    out = jax.vmap(kernel)(flat)
    return jax.tree.map(lambda x: x.reshape(q.shape[:-1] + x.shape[1:]), out)


@functools.partial(jax.jit, static_argnames=("robot", "pairs", "iterations", "epa_iterations"))
def signed_kernel(robot: Robot, q, *, pairs, iterations, epa_iterations) -> SignedDistances:
    """`signed_distances` for one validated (n_joints,) q and canonical `pairs`."""
    col_a, col_b, owner, _ = pair_tables(robot, pairs)
    points, _ = posed_colliders(robot, q, used_colliders(robot, pairs))
    one = functools.partial(signed_distance, iterations=iterations, epa_iterations=epa_iterations)
    res = jax.vmap(one)(points[col_a], points[col_b])
    arm = jax.ops.segment_min(res.signed_distance, jnp.asarray(owner), num_segments=len(pairs))
    back = jnp.asarray(robot_centre(robot), q.dtype)
    return SignedDistances(
        collider_pairs=res.signed_distance,
        arm_pairs=arm,
        converged=res.converged,
        point_a=res.point_a + back[None],
        point_b=res.point_b + back[None],
    )
