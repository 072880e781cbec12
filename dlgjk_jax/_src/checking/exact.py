"""Exact self-collision check: all collider pairs of all checked arm pairs, by GJK.

The kernel `check_state` checks one configuration; `exact_check` validates the
input, vmaps the kernel over any leading batch shape, streams large batches in
fixed-size chunks (one compilation), and shards each chunk's batch axis over all
`jax.devices()`.

Safety rule: a collider pair is "free" only when its GJK converged *and* its
certified distance lower bound exceeds `free_tolerance` (float rounding of the
support computations); everything else -- overlap, touching, non-convergence,
NaN -- is a collision.

Broadphase (paper-independent, verdict-preserving): each collider is enclosed in
a sphere about its vertex mean m (a point of the hull) and in a capsule
(`capsule.py`). For a collider pair, |m_a - m_b| is an upper bound on its distance,
and the larger of |m_a - m_b| - r_a - r_b and the capsule bound a lower bound. A
pair whose lower bound exceeds the smallest upper bound of its arm pair cannot hold
the arm pair's minimum distance, and its lower bound is positive, so it is free:
GJK is skipped for it (computed on a compact batch of the remaining pairs, see
`_compacted_gjk`). Verdicts and minimum distances are those of the full check; only
the distances of pairs that cannot be the minimum are not computed.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from ..batching import padded_chunks, padded_sizes
from ..compilation_cache import persistent_kernel
from ..geometry import grouped
from ..geometry.gjk_distance import DEFAULT_ITERATIONS, batched, compacted_update
from ..geometry.native_library import NATIVE_TARGETS
from ..geometry.support import posed, spread
from ..robots.types import Robot
from .backend import kernel_backend
from .colliders import (
    collider_poses,
    collider_tables,
    grouped_tables,
    pair_bounds,
    pair_tables,
    used_colliders,
)
from .limits import robot_home, validate_q, within_limits
from .pair_distances import certified_free, free_tolerance, one_configuration, pair_kernel

DEFAULT_CHUNK = 16384
"""States per compiled chunk in `exact_check` (bounds memory; one compilation)."""


Array = jax.Array | np.ndarray


class CheckResult(NamedTuple):
    """Self-collision verdicts for a batch of configurations of shape (...).

    `exact_check` returns NumPy arrays (host results of a batch); `check_state`, a
    traceable kernel, returns JAX arrays."""

    collision: Array
    """(...) bool, True where any checked arm pair collides (or cannot be certified)."""
    distance: Array
    """(...) smallest distance over all checked collider pairs, metres (0 when colliding)."""
    pair_collision: Array
    """(..., n_pairs) bool per arm pair, in the order of the checked pairs."""
    pair_distance: Array
    """(..., n_pairs) smallest distance per arm pair, metres: GJK's estimate, within
    its tolerance of the true distance (for reports and plots)."""
    pair_lower_bound: Array
    """(..., n_pairs) certified lower bound on each arm pair's distance, metres: the
    smallest of its collider pairs' GJK duality-gap or sphere/capsule bounds, before
    float32 pose rounding (`motions.certified_clearance`). Every proof that rests on
    a distance (motions, segments, repairs) uses this, never `pair_distance`."""
    converged: Array
    """(...) bool, every GJK query that ran converged."""


jax.export.register_namedtuple_serialization(CheckResult, serialized_name="dlgjk_jax.CheckResult")


def _reduce(n_pairs, owner, distance, lower, collide, converged, dtype):
    """`CheckResult` from (..., K) collider-pair results, K owned by arm pairs `owner`."""
    per_pair = distance.shape[:-1] + (n_pairs,)
    pair_distance = jnp.full(per_pair, jnp.inf, dtype).at[..., owner].min(distance)
    pair_lower = jnp.full(per_pair, jnp.inf, dtype).at[..., owner].min(lower)
    pair_collision = jnp.zeros(per_pair, bool).at[..., owner].max(collide)
    return CheckResult(
        collision=jnp.any(pair_collision, -1),
        distance=jnp.min(pair_distance, -1),
        pair_collision=pair_collision,
        pair_distance=pair_distance,
        pair_lower_bound=pair_lower,
        converged=jnp.all(converged, -1),
    )


def check_state(
    robot: Robot,
    q: jax.Array,
    *,
    pairs: tuple[tuple[str, str], ...] | None = None,
    iterations: int = DEFAULT_ITERATIONS,
) -> CheckResult:
    """Exact check of one configuration, GJK on every collider pair (no broadphase).

    The reference kernel: differentiable through `distance`, usable inside user jit
    and vmap. `exact_check` gives the same verdicts faster on batches.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values, SI units (integers are read as float32).
      pairs: arm pairs to check (default `robot.pairs`).
      iterations: GJK iteration bound (static).

    Returns:
      `CheckResult` with scalar `collision` and (n_pairs,) per-pair fields.

    Raises:
      ValueError: q is not one configuration of shape (n_joints,), or not real
        (`limits.joint_dtype`).
    """
    q = one_configuration(robot, q, "check_state", "exact_check (or jax.vmap(check_state))")
    return _check_state(robot, q, pairs=robot.select_pairs(pairs), iterations=iterations)


@functools.partial(jax.jit, static_argnames=("robot", "pairs", "iterations"))
def _check_state(robot, q, *, pairs, iterations):
    """`check_state`'s kernel for a validated (n_joints,) q, jitted: called eagerly it
    compiles once per robot, pairs and dtype instead of dispatching every GJK step
    (inside a user's jit it is inlined). The collider pairs of
    `pair_distances.pair_kernel`, reduced to arm pairs."""
    _, _, owner, _ = pair_tables(robot, pairs)
    res = pair_kernel(robot, q, pairs=pairs, iterations=iterations)
    return _reduce(
        len(pairs), owner, res.distance, res.lower_bound, res.collision, res.converged, q.dtype
    )


def _compacted_gjk(gather, need, iterations, block, free_tolerance=None):
    """GJK on the entries where `need`, gathered into fixed-size blocks (in check mode
    where `free_tolerance` is given: `gjk_distance.iterate`).

    Args:
      gather: maps (block,) flat query indices to the two `support.Posed` hulls of
        those queries (fields with a leading (block,) axis).
      need: (M,) bool, queries to run; the others get distance +inf, free.
      iterations: GJK iteration bound.
      block: static block size.

    Returns:
      (distance, lower_bound, converged), each (M,).
    """
    m = need.shape[0]
    dtype = gather(jnp.zeros(1, jnp.int32))[0].rot.dtype
    init = (jnp.full(m, jnp.inf, dtype), jnp.full(m, jnp.inf, dtype), jnp.ones(m, bool))

    def run(idx, _):
        res = batched(*gather(idx), iterations, free_tolerance=free_tolerance)
        return res.distance, res.distance_lower_bound, res.converged

    return compacted_update(need, block, init, run)


def _poses_and_bounds(robot: Robot, q, col_a, col_b):
    """(N, C, 3, 3) rotations and (N, C, 3) translations of every collider at the
    (N, n_joints) states, and the (N, K) sphere-or-capsule lower bounds, metres, of the
    K collider pairs `col_a`, `col_b` (pure JAX)."""
    everything = tuple(range(len(robot.colliders)))

    def one(x):
        rot, trans = collider_poses(robot, x, everything)
        return (rot, trans) + pair_bounds(robot, everything, rot, trans, col_a, col_b, "jax")

    rot, trans, bound_lower, _ = jax.vmap(one)(q)
    return rot, trans, bound_lower


def _gatherer(robot: Robot, rot, trans, col_a, col_b):
    """`_compacted_gjk`'s gather for the (N, K) queries (state, collider pair), flat
    index state * K + pair: the two `support.Posed` hulls of a (block,) index array,
    read in their own frames from the robot's collider table."""
    local = jnp.asarray(collider_tables(robot)["points"], rot.dtype)
    mean, radius = spread(local)  # (C, 3), (C,): once per collider, not per query
    k = col_a.shape[0]

    def gather(idx):
        state, pair = idx // k, idx % k
        return tuple(
            jax.vmap(posed)(local[c], rot[state, c], trans[state, c], mean[c], radius[c])
            for c in (col_a[pair], col_b[pair])
        )

    return gather


def verdicts_chunk(q, col_a, col_b, *, robot, iterations, block):
    """(N,) bool verdicts of `check_chunk` (pure JAX), verdicts only, sooner: GJK runs
    in check mode (a query stops at its first certified separation) on the collider
    pairs whose sphere-or-capsule lower bound is not > `free_tolerance` (or is NaN); every
    other pair is certified free by its bound. One round, no distances."""
    rot, trans, bound_lower = _poses_and_bounds(robot, q, col_a, col_b)
    tol = free_tolerance(q.dtype)
    need = ~(bound_lower > tol)
    _, lower, conv = _compacted_gjk(
        _gatherer(robot, rot, trans, col_a, col_b), need.reshape(-1), iterations, block, tol
    )
    free = ~need.reshape(-1) | certified_free(conv, lower, q.dtype)
    return jnp.any(~free.reshape(need.shape), -1) | ~within_limits(robot, q)


@functools.partial(jax.jit, static_argnames=("robot", "iterations", "block", "backend"))
def check_chunk(q, col_a, col_b, owner, groups, *, robot, iterations, block, backend="jax"):
    """Broadphase + two GJK rounds for a (N, n_joints) chunk.

    Round 1 runs GJK, for every state and arm pair, on the collider pair with the
    smallest (sphere or capsule) lower bound, giving an exact distance d1. Round 2 runs GJK
    (compacted) only on the collider pairs whose lower bound is <= d1 (or not
    finite): every other pair is farther than d1 and certified free by its sphere
    bound, so the arm pair's minimum distance and verdict are those of a full check.
    Where d1 = 0 (overlap) round 2 is skipped for that arm pair: its minimum is 0 and
    it collides; the skipped pairs' distances are not computed (+inf). Both rounds are
    one loop over the same compacted GJK, so its program is compiled once. With
    `backend="native"`, the bounds, both rounds and the reduction per arm pair run in
    one call of the fused native kernel (`geometry.grouped.grouped_check`, the same
    rounds state by state): nothing per collider pair leaves it.

    The arm pairs come as traced tables (`chunk_tables`: (K,) collider indices
    `col_a`, `col_b` into all the robot's colliders, (K,) arm-pair `owner`, and the
    (n_pairs, G) `groups`), so every choice of pairs with the same table shapes (each
    single arm pair of `four_arm`) shares one compiled program.
    """
    dtype = q.dtype
    if backend == "native":
        return _native_chunk(q, col_a, col_b, owner, groups.shape[0], robot, iterations)
    rot, trans, bound_lower = _poses_and_bounds(robot, q, col_a, col_b)
    gather = _gatherer(robot, rot, trans, col_a, col_b)
    n, k = bound_lower.shape
    n_pairs = groups.shape[0]

    padded = jnp.concatenate([bound_lower, jnp.full((n, 1), jnp.inf, dtype)], 1)
    first = groups[jnp.arange(n_pairs), jnp.argmin(padded[:, groups], -1)]
    rows = jnp.arange(n)[:, None]
    is_first = jnp.zeros((n, k), bool).at[rows, first].set(True)

    def round_need(r, dist):  # (n, k) bool: the queries of round r (0 or 1)
        d1 = dist[rows, first][:, owner]  # (n, k): d1 of each collider pair's arm pair
        return jnp.where(r == 0, is_first, grouped.second_round(bound_lower, d1, is_first))

    def round_(r, carry):
        dist, lower, conv, ran = carry
        need = round_need(r, dist)
        d, lo, c = _compacted_gjk(gather, need.reshape(-1), iterations, block)
        keep = need.reshape(-1)
        dist = jnp.where(keep, d, dist.reshape(-1)).reshape(n, k)
        lower = jnp.where(keep, lo, lower.reshape(-1)).reshape(n, k)
        conv = jnp.where(keep, c, conv.reshape(-1)).reshape(n, k)
        return dist, lower, conv, ran | need

    start = (jnp.full((n, k), jnp.inf, dtype), bound_lower, jnp.ones((n, k), bool))
    dist, lower, conv, ran = jax.lax.fori_loop(0, 2, round_, start + (jnp.zeros((n, k), bool),))
    dist = jnp.where(ran, dist, jnp.inf)  # skipped: not the minimum
    free = certified_free(conv, lower, dtype)
    collide = ~free | ~within_limits(robot, q)[:, None]
    return _reduce(n_pairs, owner, dist, lower, collide, conv, dtype)


def _native_chunk(q, col_a, col_b, owner, n_pairs, robot, iterations):
    """`check_chunk` on the native kernels: the (N, n_joints) chunk's collider poses
    (`kinematics.link_poses`), then one `grouped_check` call over all states and arm
    pairs, two custom calls in all."""
    everything = tuple(range(len(robot.colliders)))
    static = grouped_tables(robot, dtype=q.dtype)

    def one(x):
        rot, trans = collider_poses(robot, x, everything, backend="native")
        return grouped.grouped_check(
            *static, rot, trans, col_a, col_b, owner, n_groups=n_pairs, iterations=iterations,
            free_tolerance=free_tolerance(q.dtype), backend="native",
        )  # fmt: skip

    res = jax.vmap(one)(q)
    pair_collision = res.collide | ~within_limits(robot, q)[:, None]
    return CheckResult(
        collision=jnp.any(pair_collision, -1),
        distance=jnp.min(res.distance, -1),
        pair_collision=pair_collision,
        pair_distance=res.distance,
        pair_lower_bound=res.lower_bound,
        converged=jnp.all(res.converged, -1),
    )


def chunk_tables(robot: Robot, pairs) -> tuple[jax.Array, ...]:
    """`check_chunk`'s traced pair tables: (col_a, col_b, owner, groups) as int32
    arrays, the collider indices into all of `robot.colliders`."""
    col_a, col_b, owner, groups = pair_tables(robot, pairs)
    used = np.asarray(used_colliders(robot, pairs))
    return tuple(jnp.asarray(t, jnp.int32) for t in (used[col_a], used[col_b], owner, groups))


def _sharding(n_devices: int):
    if n_devices == 1:
        return None
    mesh = jax.sharding.Mesh(np.array(jax.local_devices()), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


def exact_check(
    robot: Robot,
    q,
    *,
    pairs: Sequence[Sequence[str]] | None = None,
    iterations: int = DEFAULT_ITERATIONS,
    chunk_size: int = DEFAULT_CHUNK,
    on_invalid: str = "raise",
    block: int | None = None,
    progress: bool | str = False,
) -> CheckResult:
    """Exact GJK self-collision check of a batch of configurations.

    Args:
      robot: the robot.
      q: (..., n_joints) joint values in `robot.joint_names` order: metres for
        prismatic joints, radians for revolute ones. float32 or float64.
      pairs: arm pairs to check, e.g. `[("LF", "RF")]`; default all `robot.pairs`.
      iterations: GJK iteration bound.
      chunk_size: states per compiled chunk (memory bound; the last chunk is padded).
      on_invalid: `"raise"` or `"collision"`, see `validate_q`.
      block: GJK compaction block of the second round (default: an eighth of a chunk).
      progress: a progress bar over chunks on stderr (a string names it) for batches
        of more than one chunk.

    Returns:
      `CheckResult` with leading shape `q.shape[:-1]`, as NumPy arrays.

    Raises:
      ValueError: bad shape, or invalid values with `on_invalid="raise"`.
    """
    arr = validate_q(robot, q, on_invalid=on_invalid)
    res = exact_check_validated(
        robot,
        arr.reshape(-1, robot.n_joints),
        pairs=robot.select_pairs(pairs),
        iterations=iterations,
        chunk_size=chunk_size,
        block=block,
        progress=progress,
    )
    return jax.tree.map(lambda x: x.reshape(arr.shape[:-1] + x.shape[1:]), res)


def exact_check_validated(
    robot: Robot,
    flat: np.ndarray,
    *,
    pairs: tuple[tuple[str, str], ...],
    iterations: int = DEFAULT_ITERATIONS,
    chunk_size: int = DEFAULT_CHUNK,
    block: int | None = None,
    progress: bool | str = False,
) -> CheckResult:
    """`exact_check` of states already through `validate_q`: the package's callers
    that validated their input once (`check_paths`, `DLGJK.check`, `check_motions`)
    check here, without validating again. An invalid state that reaches it (NaN,
    outside the limits) is still a collision: the kernel applies `within_limits`.

    Args:
      robot: the robot.
      flat: (N, n_joints) float32 or float64 validated joint values, SI units.
      pairs: canonical arm pairs (`robot.select_pairs`).
      iterations, chunk_size, block, progress: as `exact_check`'s.

    Returns:
      `CheckResult` with leading shape (N,), as NumPy arrays.
    """
    return chunked(
        check_chunk, "exact_check", robot, flat, pairs, chunk_size, progress,
        iterations=iterations, block=block,
    )  # fmt: skip


def chunked(kernel, name, robot, flat, pairs, chunk_size, progress, **static):
    """`kernel` (`check_chunk`, or `verdicts`' chunk) over padded chunks of the (N,
    n_joints) validated states, sharded over the local devices, through the persistent
    kernel cache (`name`: its file prefix); results of shape (N, ...) as NumPy arrays.

    Args:
      kernel: a jitted chunk function `(q, col_a, col_b, owner, groups, *, robot,
        backend, **static)`.
      pairs: canonical arm pairs. chunk_size, progress: as `exact_check`'s.
      **static: the kernel's other static options (`block=None`: an eighth of a chunk).
    """
    n = flat.shape[0]
    n_dev = jax.local_device_count()  # under jax.distributed each process checks its own batch
    sharding = _sharding(n_dev)
    outs = []
    tables = chunk_tables(robot, pairs)
    chunks = padded_chunks(n, chunk_size)
    backend = kernel_backend()
    desc = progress if isinstance(progress, str) else name
    show = bool(progress) and len(chunks) > 1
    for start, stop, size in tqdm(chunks, desc=desc, unit="chunk", disable=not show, leave=False):
        part = flat[start:stop]
        size = -(-size // n_dev) * n_dev  # whole shards
        if len(part) < size:
            part = np.concatenate(
                [part, np.repeat(robot_home(robot, part.dtype)[None], size - len(part), 0)]
            )
        part = jax.device_put(part, sharding) if sharding else jax.device_put(part)
        outs.append(
            jax.tree.map(
                np.asarray,
                persistent_kernel(
                    kernel,
                    name,
                    part,
                    *tables,
                    robot=robot,
                    backend=backend,
                    custom_calls=NATIVE_TARGETS if backend == "native" else (),
                    **_static_options(static, size),
                ),
            )
        )
    return jax.tree.map(lambda *xs: np.concatenate(xs)[:n], *outs)


def default_block(size: int) -> int:
    """The GJK compaction block of a chunk of `size` states: an eighth of it, 64 at least."""
    return max(64, size // 8)


def _static_options(static: dict, size: int) -> dict:
    """The chunk kernel's static options: `block` (when it takes one) defaults to
    `default_block`."""
    if "block" in static:
        return {**static, "block": static["block"] or default_block(size)}
    return static


def bucket_sizes(chunk_size: int = DEFAULT_CHUNK) -> list[int]:
    """Every padded chunk size `exact_check` can compile for (warm-up)."""
    return padded_sizes(chunk_size)
