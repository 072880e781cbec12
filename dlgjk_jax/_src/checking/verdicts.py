"""Verdicts only: `exact_collides`, the answer of `exact_check(...).collision` without
distances, sooner. With the native kernel each state runs the fused check in check
mode (`geometry.grouped.grouped_check(check_only=True)`): a collider pair's GJK stops
at the first certified separation, and a state at its first colliding arm pair, as
Pinocchio's `computeCollisionsInParallel` stops; the safety rule is the same. On the
pure-JAX path GJK runs in check mode on the collider pairs whose sphere-or-capsule
bound does not already certify them free, in one round (`exact.verdicts_chunk`).
"""

from __future__ import annotations

import functools
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry import grouped
from ..geometry.gjk_distance import DEFAULT_ITERATIONS
from ..robots.types import Robot
from .colliders import collider_poses, grouped_tables
from .exact import DEFAULT_CHUNK, chunked, default_block, verdicts_chunk
from .limits import validate_q, within_limits
from .pair_distances import free_tolerance


def exact_collides(
    robot: Robot,
    q,
    *,
    pairs: Sequence[Sequence[str]] | None = None,
    iterations: int = DEFAULT_ITERATIONS,
    chunk_size: int = DEFAULT_CHUNK,
    on_invalid: str = "raise",
) -> np.ndarray:
    """The verdicts of `exact_check`, and nothing else, sooner: with the native kernel
    each state stops at its first colliding arm pair, and a collider pair's GJK at the
    first certified separation (the check mode of `geometry.grouped.grouped_check`), as
    Pinocchio's `computeCollisionsInParallel` stops. Elsewhere it is
    `exact_check(...).collision`.

    Args:
      robot, q, pairs, iterations, chunk_size, on_invalid: as `exact_check`'s.

    Returns:
      (...,) bool, `q.shape[:-1]`: True where some checked pair collides (or cannot
      be certified free, or the state is invalid with `on_invalid="collision"`).
    """
    arr = validate_q(robot, q, on_invalid=on_invalid)
    flat = arr.reshape(-1, robot.n_joints)
    out = chunked(
        _collides_chunk, "exact_collides", robot, flat, robot.select_pairs(pairs), chunk_size,
        False, iterations=iterations,
    )  # fmt: skip
    return np.asarray(out).reshape(arr.shape[:-1])


@functools.partial(jax.jit, static_argnames=("robot", "iterations", "backend"))
def _collides_chunk(q, col_a, col_b, owner, groups, *, robot, iterations, backend="jax"):
    """(N,) bool verdicts of a chunk: the fused native kernel in check mode, or its
    pure-JAX twin `exact.verdicts_chunk` (check-mode GJK on the pairs its bounds do not
    clear)."""
    if backend != "native":
        return verdicts_chunk(
            q, col_a, col_b, robot=robot, iterations=iterations, block=default_block(q.shape[0])
        )
    everything = tuple(range(len(robot.colliders)))
    static = grouped_tables(robot, dtype=q.dtype)

    def one(x):
        rot, trans = collider_poses(robot, x, everything, backend="native")
        res = grouped.grouped_check(
            *static, rot, trans, col_a, col_b, owner, n_groups=groups.shape[0],
            iterations=iterations, free_tolerance=free_tolerance(q.dtype), check_only=True,
            backend="native",
        )  # fmt: skip
        return jnp.any(res.collide)

    return jax.vmap(one)(q) | ~within_limits(robot, q)
