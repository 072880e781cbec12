"""The check of one state's groups of collider pairs (a robot's arm pairs), fused, with
a native CPU lowering.

For the C posed colliders of one state and K collider pairs, each owned by one of G
groups, `grouped_check` gives per group its smallest distance, a certified lower bound
on it, whether it collides and whether every GJK query converged. It runs the rounds of
a broadphase that never changes a verdict or a group's minimum (`checking.exact`):

  1. every pair's sphere-or-capsule lower bound (`pair_bounds.py`);
  2. round 1: per group, GJK (`posed.py`) on its first pair of smallest lower bound
     (a NaN bound counts as smallest, as `jnp.argmin` has it), giving d1;
  3. round 2: GJK on the group's other pairs whose lower bound is not > d1 or not
     finite (`second_round`), unless d1 == 0: the group's minimum is then 0 and it
     collides. Every other pair is farther than d1, certified by its bound;
  4. per group: distance = the smallest GJK distance that ran; lower_bound = the
     smallest of each pair's GJK bound where GJK ran, else its pair bound; converged =
     every GJK that ran converged; collide = some pair is not certified free
     (`certified_free`: converged and lower bound > `free_tolerance`).

Check mode (`check_only=True`, for verdict-only callers such as the real-time guard):
GJK runs in check mode (a query stops once its separation is certified) on the pairs
whose lower bound is not > `free_tolerance`, and the state stops at its first pair that
is not certified free. `distance` is then NaN (not computed), and the group where it
stopped and every later checked group report collide True, converged False: the
state collides exactly when some `collide` is True.

Groups not in `check` are skipped: distance and lower bound +inf, collide False,
converged True.

Backends, one contract:
  * "jax": the reference for one state (GJK on every pair, the rounds as masks);
    every platform, slow on large K. `checking.exact` batches the same rounds with
    compaction for the pure-JAX path.
  * "native": the XLA FFI custom call `dlgjk_grouped_check_f32` / `_f64` (C++17,
    `geometry/native/grouped_check.cc`), CPU only: one pass per state, nothing per pair
    leaves the kernel, the states shared over `DLGJK_THREADS` threads.
  * None: "native" on CPU where the extension loaded, else "jax".

Batching: a kernel for one state; `jax.vmap` adds leading axes, taken in one call
(vmap_method="expand_dims": the static tables are not copied per state). Not
differentiable (verdicts and bounds; `posed.posed_gjk` is the differentiable kernel).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import capsule, gjk_distance
from .gjk_distance import DEFAULT_ITERATIONS
from .native_library import GROUPED_CHECK_TARGETS, check_backend, dispatch
from .pair_bounds import checked_indices, checked_operands, pair_bounds
from .posed import posed_gjk


class GroupedResult(NamedTuple):
    """Per-group results of one state (more leading axes under `jax.vmap`)."""

    distance: jax.Array
    """(G,) smallest GJK distance over the group's pairs, metres (0 on overlap, NaN for
    non-finite input; NaN in check mode; +inf for a skipped group)."""
    lower_bound: jax.Array
    """(G,) certified lower bound on the group's distance, metres."""
    collide: jax.Array
    """(G,) bool: some pair of the group is not certified free."""
    converged: jax.Array
    """(G,) bool: every GJK query of the group converged."""


def certified_free(converged, lower_bound, free_tolerance):
    """(...) bool, the safety rule for collider pairs: free only where GJK converged and
    the certified lower bound (m, same shape) exceeds `free_tolerance` (m);
    everything else (overlap, touching, non-convergence, NaN) collides."""
    return converged & (lower_bound > free_tolerance)


def second_round(bound_lower, d1, is_first):
    """(...) bool, the pairs of round 2: not their group's first pair, lower bound
    (m) not > d1 (the first pair's GJK distance, m) or not finite, and d1 != 0.
    Every argument broadcasts to the same shape, one entry per collider pair."""
    return (~(bound_lower > d1) | ~jnp.isfinite(bound_lower)) & ~is_first & ~(d1 == 0)


def grouped_check(
    table, center, radius, segment, capsule_radius, rot, trans, col_a, col_b, owner,
    check=None, *, n_groups: int | None = None, iterations: int = DEFAULT_ITERATIONS,
    free_tolerance: float, check_only: bool = False, backend: str | None = None,
) -> GroupedResult:  # fmt: skip
    """Per-group check of one state (see the module docstring).

    Args:
      table: (C, V, 3) every collider's vertices in its link frame, metres, padded by
        repeating a vertex; float32 or float64, the dtype of every result.
      center: (C, 3) bounding-sphere centres (vertex means), link frame, metres.
      radius: (C,) bounding-sphere radii, metres.
      segment: (C, 2, 3) bounding-capsule segment ends, link frame, metres.
      capsule_radius: (C,) bounding-capsule radii, metres.
      rot, trans: (C, 3, 3) and (C, 3) the colliders' poses (world = rot @ p + trans).
      col_a, col_b: (K,) integer collider indices in [0, C). Checked when concrete; a
        traced one out of range makes its group collide.
      owner: (K,) integer group of each pair, in [0, G). Checked when concrete; the
        native kernel refuses a traced one out of range (an error at run time).
      check: (G,) bool, the groups to check (default all; then `n_groups` gives G).
      n_groups: static G where `check` is not given.
      iterations: static GJK iteration bound, >= 1.
      free_tolerance: static clearance (m) a pair must exceed to be certified free.
      check_only: static; check mode (see the module docstring).
      backend: None (native on CPU where built, else JAX), "native" or "jax".

    Returns:
      `GroupedResult`, each field (G,).

    Raises:
      ValueError: a malformed argument, named in the message; or backend="native"
        where the kernel is not available.
    """
    if check is None:
        if n_groups is None or int(n_groups) < 1:
            raise ValueError("grouped_check needs `check` or n_groups >= 1")
        check = jnp.ones(int(n_groups), bool)
    ops = _operands(
        table, center, radius, segment, capsule_radius, rot, trans, col_a, col_b, owner, check
    )
    gjk_distance.check_iterations(iterations)
    free_tolerance = float(free_tolerance)
    if not np.isfinite(free_tolerance) or free_tolerance < 0:
        raise ValueError(f"free_tolerance must be a finite number >= 0 (metres), got "
                         f"{free_tolerance!r}")  # fmt: skip
    check_backend(backend)
    options = dict(iterations=iterations, free_tolerance=free_tolerance, check_only=check_only)

    def native(*args):
        return _native_kernel(*args, **options)

    def reference(*args):
        return _jax_kernel(*args, **options)

    return dispatch(backend, native, reference, *ops)


def _operands(table, center, radius, segment, capsule_radius, rot, trans, col_a, col_b, owner,
              check):  # fmt: skip
    """The operands as JAX arrays in the table's dtype (indices int32), checked: the
    table here, the bound tables, poses and collider pairs by `pair_bounds`' own check,
    `owner` and `check` against the G groups."""
    table = jnp.asarray(table)
    if table.dtype not in GROUPED_CHECK_TARGETS:
        raise ValueError(f"table must be float32 or float64, got {table.dtype}")
    if table.ndim != 3 or table.shape[-1] != 3 or 0 in table.shape:
        raise ValueError(f"table must be a (C, V, 3) array with C, V >= 1, got {table.shape}")
    n_col = table.shape[0]
    if jnp.shape(trans) != (n_col, 3):
        raise ValueError(f"trans must have shape {(n_col, 3)} (C = {n_col} colliders), got "
                         f"{jnp.shape(trans)}")  # fmt: skip
    trans = jnp.asarray(trans)
    if not (jnp.issubdtype(trans.dtype, jnp.floating) or jnp.issubdtype(trans.dtype, jnp.integer)):
        raise ValueError(f"trans must be a real array, got {trans.dtype}")
    bounds = checked_operands(center, radius, segment, capsule_radius, rot,
                              trans.astype(table.dtype), col_a, col_b)  # fmt: skip
    check = jnp.asarray(check)
    if check.ndim != 1 or check.dtype != jnp.bool_:
        raise ValueError(f"check must be a (G,) bool array, got {check.shape} {check.dtype}")
    k = bounds[-1].shape[0]
    if jnp.shape(owner) != (k,):
        raise ValueError(f"owner must have shape {(k,)} (K = {k} pairs), got {jnp.shape(owner)}")
    owner = checked_indices("owner", owner, check.shape[0], "group")
    return (table, *bounds, owner, check)


def _first_smallest(bound, member):
    """(G,) int: each group's first pair of smallest bound, a NaN bound counting as
    smallest (the first NaN, as `jnp.argmin` has it); K for a group without pairs.

    Args:
      bound: (K,) the pairs' lower bounds, metres.
      member: (G, K) bool, pair k is in (checked) group g.
    """
    k = bound.shape[0]
    nan = member & jnp.isnan(bound)[None]
    smallest = jnp.min(jnp.where(member & ~nan, bound[None], jnp.inf), -1, keepdims=True)
    finite_first = jnp.argmax(member & ~nan & (bound[None] == smallest), -1)
    first = jnp.where(jnp.any(nan, -1), jnp.argmax(nan, -1), finite_first)
    return jnp.where(jnp.any(member, -1), first, k)


def _native_kernel(table, center, radius, segment, capsule_radius, rot, trans, col_a, col_b,
                   owner, check, *, iterations, free_tolerance, check_only):  # fmt: skip
    """The XLA FFI custom call (CPU): a `GroupedResult`."""
    g, dtype = check.shape[0], table.dtype
    value, flag = jax.ShapeDtypeStruct((g,), dtype), jax.ShapeDtypeStruct((g,), jnp.bool_)
    call = jax.ffi.ffi_call(
        GROUPED_CHECK_TARGETS[np.dtype(dtype)][0],
        GroupedResult(distance=value, lower_bound=value, collide=flag, converged=flag),
        vmap_method="expand_dims",
    )
    return GroupedResult(*call(
        table, center, radius, segment, capsule_radius, rot, trans, col_a, col_b, owner, check,
        iterations=np.int64(iterations),
        tolerance_eps=np.float64(gjk_distance.TOLERANCE_EPS),
        relative_gap_eps=np.float64(gjk_distance.RELATIVE_GAP_EPS),
        margin_eps=np.float64(capsule.MARGIN_EPS),
        free_tolerance=np.float64(free_tolerance),
        check_only=bool(check_only),
    ))  # fmt: skip


def _jax_kernel(table, center, radius, segment, capsule_radius, rot, trans, col_a, col_b,
                owner, check, *, iterations, free_tolerance, check_only):  # fmt: skip
    """The pure-JAX reference for one state, a `GroupedResult`: every pair's GJK, the
    rounds as masks."""
    g, dtype = check.shape[0], table.dtype
    bound, _ = pair_bounds(center, radius, segment, capsule_radius, rot, trans, col_a, col_b,
                           backend="jax")  # fmt: skip
    member = (owner[None, :] == jnp.arange(g)[:, None]) & check[:, None]  # (G, K)
    inf = jnp.asarray(jnp.inf, dtype)

    def run(free_tol):
        res = posed_gjk(table, col_a, rot, trans, col_b, rot, trans, None, col_a, col_b,
                        iterations=iterations, free_tolerance=free_tol, backend="jax")  # fmt: skip
        return res.distance, res.lower_bound, res.converged

    if check_only:
        ran = ~(bound > free_tolerance)
        dist, lower, conv = run(free_tolerance)
        dist = jnp.full(g, jnp.nan, dtype)
    else:
        first = _first_smallest(bound, member)  # (G,) pair index; K for an empty group
        k = col_a.shape[0]
        is_first = jnp.zeros(k, bool).at[first].set(True, mode="drop")
        dist, lower, conv = run(None)
        d1 = dist[jnp.minimum(first, k - 1)][owner]
        ran = (is_first | second_round(bound, d1, is_first)) & check[owner]
        dist = jnp.min(jnp.where(member & ran[None], dist[None], inf), -1)
    lower = jnp.where(ran, lower, bound)
    conv = jnp.where(ran, conv, True)
    collide_pair = ~certified_free(conv, lower, free_tolerance)
    return GroupedResult(
        distance=jnp.where(check, dist, inf),
        lower_bound=jnp.min(jnp.where(member, lower[None], inf), -1),
        collide=jnp.any(member & collide_pair[None], -1),
        converged=jnp.all(~member | conv[None], -1),
    )
