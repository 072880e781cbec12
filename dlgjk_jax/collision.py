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

from .capsule import fit_capsule
from .capsule import lower_bound as capsule_lower_bound
from .gjk import DEFAULT_ITERATIONS, compacted_update, gjk, gjk_batch
from .kinematics import link_frames
from .robot import Robot

DEFAULT_CHUNK = 16384
"""States per compiled chunk in `exact_check` (bounds memory; one compilation)."""
LIMIT_TOLERANCE = 1e-7
"""Joint values this far (m or rad) outside a limit still count as inside: rounding of
values written as text or in float32 (float32(pi / 2) - pi / 2 = 4.4e-8). Collider
points then move < 0.3 um beyond the grid, inside `threshold.ROUNDING_SLACK_M`.
Limits are first rounded to the dtype of the joint values, so the float32 rounding of
a limit (e.g. float32(pi / 2) > pi / 2) is inside."""


def free_tolerance(dtype) -> float:
    """Certified clearance (m) below which a pair counts as colliding: 1e-5 m in
    float32, 1e-9 m in float64 (float rounding of metre-scale support points)."""
    return 1e-5 if jnp.dtype(dtype) == jnp.float32 else 1e-9


class CheckResult(NamedTuple):
    """Self-collision verdicts for a batch of configurations of shape (...)."""

    collision: jax.Array
    """(...) bool, True where any checked arm pair collides (or cannot be certified)."""
    distance: jax.Array
    """(...) smallest distance over all checked collider pairs, metres (0 when colliding)."""
    pair_collision: jax.Array
    """(..., n_pairs) bool per arm pair, in the order of the checked pairs."""
    pair_distance: jax.Array
    """(..., n_pairs) smallest distance per arm pair, metres."""
    converged: jax.Array
    """(...) bool, every GJK query that ran converged."""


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


def collider_poses(robot: Robot, q: jax.Array, colliders: tuple[int, ...] | None = None):
    """Rotations and translations of the colliders' links for one configuration.

    Only the links that carry the requested colliders (and their ancestors) are computed.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values, SI units.
      colliders: static collider indices (default all).

    Returns:
      (rot, trans): (n_sel, 3, 3) and (n_sel, 3), link frame to T0 (metres), for the
      selected colliders in the given order.
    """
    tables = collider_tables(robot)
    colliders = tuple(range(len(robot.colliders))) if colliders is None else colliders
    frames = link_frames(robot.links, q, sorted({int(tables["link"][c]) for c in colliders}))
    transforms = jnp.stack([frames[int(tables["link"][c])] for c in colliders])
    return transforms[:, :3, :3], transforms[:, :3, 3]


def pose_points(local: jax.Array, rot: jax.Array, trans: jax.Array) -> jax.Array:
    """(..., n, 3) points `rot @ p + trans` for local points (..., n, 3), rot (..., 3, 3)
    and trans (..., 3) (broadcast-and-sum: fuses across batches on CPU)."""
    return jnp.sum(local[..., :, None, :] * rot[..., None, :, :], -1) + trans[..., None, :]


def posed_colliders(robot: Robot, q: jax.Array, colliders: tuple[int, ...] | None = None):
    """World-frame collider vertices and bounding-sphere centres for one configuration.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values, SI units.
      colliders: static collider indices (default all).

    Returns:
      (points, centers): (n_sel, n_max, 3) and (n_sel, 3), metres in T0, for the
      selected colliders in the given order.
    """
    tables = collider_tables(robot)
    colliders = tuple(range(len(robot.colliders))) if colliders is None else colliders
    rot, trans = collider_poses(robot, q, colliders)
    local = jnp.asarray(tables["points"][list(colliders)], q.dtype)
    center = jnp.asarray(tables["center"][list(colliders)], q.dtype)
    return pose_points(local, rot, trans), pose_points(center[:, None], rot, trans)[:, 0]


@functools.lru_cache(maxsize=None)
def checked_limits(robot: Robot, dtype) -> tuple[np.ndarray, np.ndarray]:
    """The range every joint value must lie in: the one limit rule of the package.

    The robot's limits, with [-pi, pi] for continuous joints (`validate_q` wraps them
    into it), rounded to `dtype` and widened by `LIMIT_TOLERANCE` in that dtype.

    Returns:
      (lower, upper), each (n_joints,) of `dtype`, metres or radians (read-only).
    """
    dtype = np.dtype(dtype)
    lower, upper = robot.sample_range
    tol = dtype.type(LIMIT_TOLERANCE)
    out = (lower.astype(dtype) - tol, upper.astype(dtype) + tol)
    for a in out:
        a.flags.writeable = False
    return out


def within_limits(robot: Robot, q: jax.Array) -> jax.Array:
    """(...) bool: all joint values finite and inside `checked_limits` (traceable).

    Continuous joints must already be wrapped into [-pi, pi] (`validate_q` does it on
    the host); an unwrapped value counts as out of range, hence as a collision."""
    lower, upper = (jnp.asarray(x) for x in checked_limits(robot, q.dtype))
    lower, upper = jnp.broadcast_to(lower, q.shape), jnp.broadcast_to(upper, q.shape)
    return jnp.all(jnp.isfinite(q) & (q >= lower) & (q <= upper), axis=-1)


def invalid_values(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(..., n_joints) bool, host side: NaN, infinite or outside `checked_limits`.

    Args:
      q: (..., n_joints) floating joint values, SI units, continuous joints wrapped
        (`wrap_continuous`).
    """
    lower, upper = checked_limits(robot, q.dtype)
    return ~np.isfinite(q) | (q < lower) | (q > upper)


def wrap_continuous(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Continuous joints wrapped into [-pi, pi], computed in float64 (at least q's
    own precision) and returned in q's dtype.

    Wrapping before any cast to float32 keeps the angle: float32 cannot hold 1,000
    turns plus a few millimetres of arc, float64 can; and the turns are removed with
    float64's 2 pi, as float32's differs from 2 pi by 1.7e-7 rad.

    Args:
      q: (..., n_joints) floating joint values, SI units.

    Returns:
      (..., n_joints) of q's dtype; a new array where the robot has continuous joints.
    """
    continuous = _continuous_mask(robot)
    if not continuous.any():
        return q
    wide = q.astype(np.promote_types(q.dtype, np.float64))  # float32(2 pi) != 2 pi
    wrapped = (np.mod(wide + np.pi, 2 * np.pi) - np.pi).astype(q.dtype)
    return np.where(continuous, wrapped, q)


@functools.lru_cache(maxsize=None)
def _continuous_mask(robot: Robot) -> np.ndarray:
    return np.array([t == "continuous" for t in robot.joint_types], bool)


def sphere_bounds(robot, pairs, q):
    """Posed colliders of one state and the sphere-or-capsule bounds of its collider pairs.

    Returns:
      (points, lower, upper): (n_used, n_max, 3) metres; (K,) lower and upper bounds
      on each collider pair's distance, metres (see the module docstring).
    """
    used = used_colliders(robot, pairs)
    rot, trans, lower, upper = _pose_bounds(robot, pairs, q)
    local = jnp.asarray(collider_tables(robot)["points"][list(used)], q.dtype)
    return pose_points(local, rot, trans), lower, upper


def _pose_bounds(robot, pairs, q):
    """(rot, trans, lower, upper): the used colliders' poses (see `collider_poses`) and
    bounds (K,) on the distances of the collider pairs of one state, metres: the
    larger of the sphere and capsule lower bounds, the centre distance above."""
    used = list(used_colliders(robot, pairs))
    tables = collider_tables(robot)
    col_a, col_b, _, _ = pair_tables(robot, pairs)
    rot, trans = collider_poses(robot, q, tuple(used))
    center = jnp.asarray(tables["center"][used], q.dtype)
    centers = pose_points(center[:, None], rot, trans)[:, 0]
    upper = jnp.linalg.norm(centers[col_a] - centers[col_b], axis=-1)
    radius = jnp.asarray(tables["radius"][used], q.dtype)
    sphere = upper - radius[col_a] - radius[col_b]
    segment = pose_points(jnp.asarray(tables["segment"][used], q.dtype), rot, trans)
    cap_radius = jnp.asarray(tables["capsule_radius"][used], q.dtype)
    scale = jnp.max(jnp.abs(centers)) + jnp.max(radius)
    capsule = jax.vmap(capsule_lower_bound, in_axes=(0, 0, 0, 0, None))(
        segment[col_a], cap_radius[col_a], segment[col_b], cap_radius[col_b], scale
    )
    return rot, trans, jnp.maximum(sphere, capsule), upper


def _reduce(pairs, owner, distance, collide, converged, dtype):
    n_pairs = len(pairs)
    pair_distance = jnp.full(distance.shape[:-1] + (n_pairs,), jnp.inf, dtype)
    pair_distance = pair_distance.at[..., owner].min(distance)
    pair_collision = jnp.zeros(distance.shape[:-1] + (n_pairs,), bool).at[..., owner].max(collide)
    return CheckResult(
        collision=jnp.any(pair_collision, -1),
        distance=jnp.min(pair_distance, -1),
        pair_collision=pair_collision,
        pair_distance=pair_distance,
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
      q: (n_joints,) joint values, SI units.
      pairs: arm pairs to check (default `robot.pairs`).
      iterations: GJK iteration bound (static).

    Returns:
      `CheckResult` with scalar `collision` and (n_pairs,) per-pair fields.
    """
    pairs = robot.pairs if pairs is None else pairs
    col_a, col_b, owner, _ = pair_tables(robot, pairs)
    points, _ = posed_colliders(robot, q, used_colliders(robot, pairs))
    res = jax.vmap(functools.partial(gjk, iterations=iterations))(points[col_a], points[col_b])
    free = res.converged & (res.distance_lower_bound > free_tolerance(q.dtype))
    collide = ~free | ~within_limits(robot, q)
    return _reduce(pairs, owner, res.distance, collide, res.converged, q.dtype)


def _compacted_gjk(gather, need, iterations, block):
    """GJK on the entries where `need`, gathered into fixed-size blocks.

    Args:
      gather: maps (block,) flat query indices to ((block, n, 3), (block, n, 3))
        collider vertices.
      need: (M,) bool, queries to run; the others get distance +inf, free.
      iterations: GJK iteration bound.
      block: static block size.

    Returns:
      (distance, lower_bound, converged), each (M,).
    """
    m = need.shape[0]
    dtype = gather(jnp.zeros(1, jnp.int32))[0].dtype
    init = (jnp.full(m, jnp.inf, dtype), jnp.full(m, jnp.inf, dtype), jnp.ones(m, bool))

    def run(idx, _):
        res = gjk_batch(*gather(idx), iterations=iterations)
        return res.distance, res.distance_lower_bound, res.converged

    return compacted_update(need, block, init, run)


@functools.partial(jax.jit, static_argnames=("robot", "pairs", "iterations", "block"))
def _check_chunk(q, *, robot, pairs, iterations, block):
    """Broadphase + two GJK rounds for a (N, n_joints) chunk.

    Round 1 runs GJK, for every state and arm pair, on the collider pair with the
    smallest (sphere or capsule) lower bound, giving an exact distance d1. Round 2 runs GJK
    (compacted) only on the collider pairs whose lower bound is <= d1 (or not
    finite): every other pair is farther than d1 and certified free by its sphere
    bound, so the arm pair's minimum distance and verdict are those of a full check.
    Where d1 = 0 (overlap) round 2 is skipped for that arm pair: its minimum is 0 and
    it collides; the skipped pairs' distances are not computed (+inf).
    """
    col_a, col_b, owner, groups = pair_tables(robot, pairs)
    col_a, col_b = jnp.asarray(col_a), jnp.asarray(col_b)
    dtype = q.dtype
    rot, trans, bound_lower, _ = jax.vmap(lambda x: _pose_bounds(robot, pairs, x))(q)
    local = jnp.asarray(collider_tables(robot)["points"][list(used_colliders(robot, pairs))], dtype)
    n, k = bound_lower.shape
    kernel = functools.partial(gjk_batch, iterations=iterations)

    def posed(state, col):  # vertices of colliders col (...) at states state (...)
        return pose_points(local[col], rot[state, col], trans[state, col])

    padded = jnp.concatenate([bound_lower, jnp.full((n, 1), jnp.inf, dtype)], 1)
    first = jnp.asarray(groups)[jnp.arange(len(pairs)), jnp.argmin(padded[:, groups], -1)]
    rows = jnp.arange(n)[:, None]
    res1 = kernel(
        posed(rows, col_a[first]).reshape(-1, *local.shape[1:]),
        posed(rows, col_b[first]).reshape(-1, *local.shape[1:]),
    )
    d1 = res1.distance.reshape(n, -1)

    is_first = jnp.zeros((n, k), bool).at[rows, first].set(True)
    need = (~(bound_lower > d1[:, owner]) | ~jnp.isfinite(bound_lower)) & ~is_first
    # d1 == 0 (the first pair overlaps): the arm pair's minimum distance is 0 and it
    # collides whatever its other pairs do, so round 2 has nothing to add for it.
    need &= ~(d1[:, owner] == 0)

    def gather(idx):
        state, pair = idx // k, idx % k
        return posed(state, col_a[pair]), posed(state, col_b[pair])

    dist, lower, conv = _compacted_gjk(gather, need.reshape(-1), iterations, block)
    dist, lower, conv = dist.reshape(n, k), lower.reshape(n, k), conv.reshape(n, k)

    dist = jnp.where(need, dist, jnp.inf).at[rows, first].set(d1)  # skipped: not the minimum
    lower = (
        jnp.where(need, lower, bound_lower)
        .at[rows, first]
        .set(res1.distance_lower_bound.reshape(n, -1))
    )
    conv = jnp.where(need, conv, True).at[rows, first].set(res1.converged.reshape(n, -1))
    free = conv & (lower > free_tolerance(dtype))
    collide = ~free | ~within_limits(robot, q)[:, None]
    return _reduce(pairs, owner, dist, collide, conv, dtype)


def validate_q(robot: Robot, q, *, on_invalid: str = "raise") -> np.ndarray:
    """Check and normalise host-side joint values: the one entry of every checker.

    Continuous joints are wrapped into [-pi, pi] in the input's own precision
    (`wrap_continuous`), before any cast; then shape, finiteness and
    `checked_limits` are checked.

    Args:
      q: (..., n_joints) joint values, SI units.
      on_invalid: `"raise"` (default) or `"collision"` (invalid states are reported
        as colliding by the checkers).

    Returns:
      q as a floating NumPy array of its own precision (integers: float32), continuous
      joints wrapped.

    Raises:
      ValueError: wrong shape; or, with `on_invalid="raise"`, a NaN, infinite or
        out-of-limit value (the message names the joint and the state index).
    """
    if on_invalid not in ("raise", "collision"):
        raise ValueError(f"on_invalid must be 'raise' or 'collision', got {on_invalid!r}")
    arr = np.asarray(q)
    if not np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float32)
    if arr.ndim < 1 or arr.shape[-1] != robot.n_joints:
        raise ValueError(
            f"q must have shape (..., {robot.n_joints}) with joints "
            f"{robot.joint_names[:2]}...; got shape {arr.shape}"
        )
    arr = wrap_continuous(robot, arr)
    if on_invalid == "raise":
        flat = arr.reshape(-1, robot.n_joints)
        bad = invalid_values(robot, flat)
        if bad.any():
            state, joint = (int(i) for i in np.argwhere(bad)[0])
            value = float(flat[state, joint])
            where = tuple(int(i) for i in np.unravel_index(state, arr.shape[:-1]))
            raise ValueError(
                f"invalid joint value {value!r} for {robot.joint_names[joint]} in state "
                f"{where}: limits are "
                f"[{robot.lower[joint]:.6g}, {robot.upper[joint]:.6g}] (SI units); "
                f"{int(bad.any(-1).sum())} invalid state(s). Pass on_invalid='collision' to "
                f"report such states as colliding instead."
            )
    return arr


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
    pairs = robot.pairs if pairs is None else tuple(tuple(p) for p in pairs)
    for p in pairs:
        robot.pair_index(p)
    batch = arr.shape[:-1]
    flat = arr.reshape(-1, robot.n_joints)
    n = flat.shape[0]
    n_dev = jax.local_device_count()  # under jax.distributed each process checks its own batch
    sharding = _sharding(n_dev)
    outs = []
    starts = range(0, max(n, 1), chunk_size)
    desc = progress if isinstance(progress, str) else "exact_check"
    show = bool(progress) and len(starts) > 1
    for start in tqdm(starts, desc=desc, unit="chunk", disable=not show, leave=False):
        part = flat[start : start + chunk_size]
        size = -(-min(_bucket(len(part), n, chunk_size), chunk_size) // n_dev) * n_dev
        if len(part) < size:
            part = np.concatenate(
                [part, np.repeat(robot_home(robot, part.dtype)[None], size - len(part), 0)]
            )
        part = jax.device_put(part, sharding) if sharding else jnp.asarray(part)
        outs.append(
            jax.tree.map(
                np.asarray,
                _check_chunk(
                    part,
                    robot=robot,
                    pairs=pairs,
                    iterations=iterations,
                    block=block or max(64, size // 8),
                ),
            )
        )
    res = jax.tree.map(lambda *xs: np.concatenate(xs)[:n], *outs)
    return jax.tree.map(lambda x: x.reshape(batch + x.shape[1:]), res)


def _bucket(part: int, total: int, chunk_size: int) -> int:
    """Padded size of a chunk of `part` states from a batch of `total`: the chunk size
    for every chunk of a batch larger than one chunk (the last one is padded), else
    the smallest 64 * 4**k >= part. At most five compilations per (robot, pairs) for
    the default chunk of 16384 = 64 * 4**4, and no new one in steady state."""
    if total > chunk_size or part >= chunk_size:
        return chunk_size
    size = 64
    while size < part:
        size *= 4
    return size


def bucket_sizes(chunk_size: int = DEFAULT_CHUNK) -> list[int]:
    """Every padded chunk size `exact_check` can compile for (warm-up)."""
    sizes, size = [], 64
    while size < chunk_size:
        sizes.append(size)
        size *= 4
    return sizes + [chunk_size]


def robot_home(robot: Robot, dtype=np.float32) -> np.ndarray:
    """(n_joints,) a configuration inside the limits (mid-range; used for padding)."""
    lower, upper = robot.sample_range
    return ((lower + upper) / 2).astype(dtype)
