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
the collision cost of trajectory optimisation. `nearest_signed_distances(robot, q,
count)` gives them for the `count` pairs nearest by GJK's distance only, which is all a
hinge on the signed distance needs where no more pairs are within its margin.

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
from ..geometry.posed_signed import posed_signed_distance
from ..robots.kinematics import robot_centre
from ..robots.types import Robot, joint_dtype
from .colliders import collider_points, collider_poses, pair_tables, used_colliders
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


def configurations(robot: Robot, q, who: str) -> jax.Array:
    """q as (..., n_joints) real configurations (`joint_dtype`), the input rule of the
    batched signed distances; ValueError naming `who`."""
    q = jnp.asarray(q)
    q = q.astype(joint_dtype(q.dtype))
    if q.ndim < 1 or q.shape[-1] != robot.n_joints:
        raise ValueError(f"{who}: q must have shape (..., {robot.n_joints}), got {q.shape}")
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
    """(..., K) metres: positive where separation is certified (never more than the
    true distance: GJK's certified lower bound where it did not converge), else minus
    the penetration depth."""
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
    q = configurations(robot, q, "signed_distances")
    flat = q.reshape(-1, robot.n_joints)
    kernel = functools.partial(
        signed_kernel, robot, pairs=robot.select_pairs(pairs), iterations=iterations,
        epa_iterations=epa_iterations,
    )  # fmt: skip
    out = jax.vmap(kernel)(flat)
    return jax.tree.map(lambda x: x.reshape(q.shape[:-1] + x.shape[1:]), out)


@functools.partial(jax.jit, static_argnames=("robot", "pairs", "iterations", "epa_iterations"))
def signed_kernel(robot: Robot, q, *, pairs, iterations, epa_iterations) -> SignedDistances:
    """`signed_distances` for one validated (n_joints,) q and canonical `pairs`:
    `posed_signed_distance` on the colliders' hull table and link poses (the native
    kernel on CPU, the pure-JAX one elsewhere)."""
    col_a, col_b, owner, _ = pair_tables(robot, pairs)
    a, b = jnp.asarray(col_a, jnp.int32), jnp.asarray(col_b, jnp.int32)
    res, witness = _signed(robot, q, pairs, a, b, iterations, epa_iterations)
    arm = jax.ops.segment_min(res.signed_distance, jnp.asarray(owner), num_segments=len(pairs))
    return SignedDistances(
        collider_pairs=res.signed_distance,
        arm_pairs=arm,
        converged=res.converged,
        point_a=witness[0],
        point_b=witness[1],
    )


def _signed(robot: Robot, q, pairs, a, b, iterations: int, epa_iterations: int):
    """(`PosedSignedResult` of the (k,) collider pairs a[i]-b[i] (int32 indices into
    `used_colliders`), ((k, 3), (k, 3)) witness points on a and on b, metres in T0) at
    one configuration q."""
    used = used_colliders(robot, pairs)
    rot, trans = collider_poses(robot, q, used)
    table = collider_points(robot, used, q.dtype)
    res = posed_signed_distance(table, a, rot, trans, b, rot, trans, None, a, b,
                                iterations=iterations, epa_iterations=epa_iterations)  # fmt: skip
    back = jnp.asarray(robot_centre(robot), q.dtype)  # posed relative to it: back to T0
    witness = (_witness(table, a, rot, trans, res.ia, res.lam) + back[None],
               _witness(table, b, rot, trans, res.ib, res.lam) + back[None])  # fmt: skip
    return res, witness


def nearest_signed_distances(
    robot: Robot,
    q,
    count: int,
    *,
    pairs=None,
    iterations: int = DEFAULT_ITERATIONS,
    epa_iterations: int = epa.DEFAULT_ITERATIONS,
) -> tuple[jax.Array, jax.Array]:
    """Signed distances of the `count` collider pairs nearest by GJK's distance, for
    configurations q.

    GJK's distance (`pair_kernel`: the native kernel on CPU) ranks every checked
    collider pair at each configuration, outside the gradient; `signed_distance` (GJK,
    then EPA inside) then runs on the `count` nearest only. Any pair left out is at
    least as far apart as every pair kept, so a cost that is zero beyond a margin (the
    hinge of `path_cost`) is unchanged wherever no more than `count` pairs are within
    the margin; overlapping pairs (distance 0) beyond `count` are left out in index order.

    Args:
      robot: the robot (static).
      q: (..., n_joints) joint values, SI units.
      count: pairs kept per configuration (static, >= 1); all of them, in
        `collider_pair_table` order and unranked, when the robot has no more (then this
        is `signed_distances`' `collider_pairs`).
      pairs: arm pairs (default `robot.pairs`).
      iterations, epa_iterations: GJK's and EPA's iteration bounds (static).

    Returns:
      (signed, index): (..., min(count, K)) metres, differentiable in q as
      `signed_distances`; and their (..., min(count, K)) int indices into
      `collider_pair_table`.

    Raises:
      ValueError: q's last axis is not n_joints, q is not real, or count < 1.
    """
    if count < 1:
        raise ValueError(f"nearest_signed_distances: count must be >= 1, got {count}")
    q = configurations(robot, q, "nearest_signed_distances")
    kernel = functools.partial(
        nearest_kernel, robot, pairs=robot.select_pairs(pairs), count=count,
        iterations=iterations, epa_iterations=epa_iterations,
    )  # fmt: skip
    signed, index = jax.vmap(kernel)(q.reshape(-1, robot.n_joints))
    lead = q.shape[:-1]
    return signed.reshape(lead + signed.shape[1:]), index.reshape(lead + index.shape[1:])


@functools.partial(
    jax.jit, static_argnames=("robot", "pairs", "count", "iterations", "epa_iterations")
)
def nearest_kernel(robot: Robot, q, *, pairs, count, iterations, epa_iterations):
    """`nearest_signed_distances` for one validated (n_joints,) q: ((k,), (k,))."""
    col_a, col_b, _, _ = pair_tables(robot, pairs)
    if count >= len(col_a):  # every pair: nothing to rank
        index = jnp.arange(len(col_a))
    else:
        ranked = pair_kernel(robot, jax.lax.stop_gradient(q), pairs=pairs, iterations=iterations)
        distance = jnp.where(jnp.isnan(ranked.distance), 0.0, ranked.distance)  # NaN: nearest
        _, index = jax.lax.top_k(-distance, count)
    a = jnp.asarray(col_a, jnp.int32)[index]
    b = jnp.asarray(col_b, jnp.int32)[index]
    return _signed(robot, q, pairs, a, b, iterations, epa_iterations)[0].signed_distance, index
