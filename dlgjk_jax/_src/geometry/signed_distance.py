"""Signed distance between two convex shapes: GJK's distance outside, minus EPA's
penetration depth inside.

`signed_distance(points_a, points_b)` is the cost a trajectory optimiser needs: unlike
GJK's distance, which is 0 for every overlapping pair and so has no gradient there, it
is negative inside, and its gradient pushes the shapes apart (`epa.py`). One pair; batch
it with `jax.vmap`.

The sign never lies. The result is positive only where GJK's certified lower bound on
the distance is positive (`gjk_distance`'s certificate, valid in any arithmetic), so an
overlapping pair never gets a positive signed distance; everywhere else it is minus a
depth >= 0. A separated pair gets a negative value only where GJK could not certify its
clearance: within GJK's tolerance of contact (a depth of at most that tolerance), or
GJK out of iterations without finding the origin inside (then 0, `converged` False).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import epa
from . import gjk_distance as gjk_lib
from .support import Shape


class SignedDistance(NamedTuple):
    """Result of one signed-distance query (add leading axes when vmapped)."""

    signed_distance: jax.Array
    """() metres: where separation is certified, the distance (GJK's certified lower
    bound where GJK did not converge: never more than the true distance), else minus
    the penetration depth (<= 0)."""
    point_a: jax.Array
    """(3,) witness point on A: nearest B outside, deepest into B inside."""
    point_b: jax.Array
    """(3,) witness point on B."""
    distance_lower_bound: jax.Array
    """() GJK's certified lower bound on the distance, metres (> 0: separated)."""
    converged: jax.Array
    """() bool: GJK converged (separated), or EPA's bracket closed (inside)."""


def signed_distance(
    points_a: jax.Array,
    points_b: jax.Array,
    *,
    iterations: int = gjk_lib.DEFAULT_ITERATIONS,
    epa_iterations: int = epa.DEFAULT_ITERATIONS,
    tolerance: float | jax.Array | None = None,
) -> SignedDistance:
    """Signed distance between the convex hulls of two point sets (one pair; vmap to
    batch): GJK's distance where they are certainly apart (its certified lower bound
    where GJK did not converge), minus the penetration depth (EPA, seeded by GJK's
    final simplex) where they may overlap.

    Args:
      points_a: (n_a, 3) points of shape A, metres, n_a >= 1.
      points_b: (n_b, 3) points of shape B, metres, cast to the dtype of `points_a`.
      iterations: static GJK iteration bound, 1 to `gjk_distance.MAX_ITERATIONS`.
      epa_iterations: static EPA iteration bound, 1 to `gjk_distance.MAX_ITERATIONS`.
      tolerance: GJK's duality-gap tolerance and EPA's bracket tolerance, metres; default
        `gjk_distance.default_tolerance`.

    Returns:
      `SignedDistance`; `signed_distance` is differentiable w.r.t. both point sets (finite
      everywhere; the envelope gradient wherever the nearest features are unique).

    Raises:
      ValueError: as `gjk` (bad shapes, iterations or tolerance).
    """
    points_a, points_b = gjk_lib.checked_points(points_a, points_b, batched=False)
    gjk_lib.check_iterations(iterations)
    gjk_lib.check_iterations(epa_iterations)
    return signed_query(points_a, points_b, tolerance, iterations, epa_iterations)[0]


def signed_query(
    points_a: Shape, points_b: Shape, tolerance, iterations: int, epa_iterations: int
) -> tuple[SignedDistance, jax.Array, jax.Array, jax.Array]:
    """`signed_distance` of checked shapes (point sets or `support.Posed` hulls), with
    the face that gives its value: (result, (4,) int32 indices into A, (4,) into B,
    (4,) weights), GJK's final simplex where the value is GJK's distance (or 0), EPA's
    nearest face (and a 4th weight 0) where it is minus a depth. The one rule of the
    sign, shared with the native kernel's reference (`posed_signed.py`)."""
    valid = gjk_lib.tolerance_ok(tolerance)
    a, b, tol = gjk_lib.constants(points_a, points_b, tolerance)
    st = gjk_lib.iterate(a, b, gjk_lib.init(a, b), tol, iterations)
    out = gjk_lib.finish(points_a, points_b, st)
    grown = epa.iterate(a, b, epa.seed(a, b, st, epa_iterations), tol, epa_iterations)
    pen = epa.finish(points_a, points_b, grown)
    lower = jnp.where(valid, out.distance_lower_bound, 0.0)
    apart = lower > 0
    inside = ~apart & st.overlap  # EPA ran (`epa.seed`); else GJK stopped short: 0
    short = jnp.where(jnp.isfinite(out.distance), 0.0, jnp.nan)  # NaN for non-finite input
    clearance = jnp.where(out.converged, out.distance, lower)  # never above the true one
    result = SignedDistance(
        signed_distance=jnp.where(apart, clearance, -jnp.where(inside, pen.depth, short)),
        point_a=jnp.where(inside, pen.point_a, out.point_a),
        point_b=jnp.where(inside, pen.point_b, out.point_b),
        distance_lower_bound=lower,
        converged=valid & jnp.where(apart, out.converged, inside & pen.converged),
    )
    zero = jnp.zeros(1, jnp.int32)
    ia = jnp.where(inside, jnp.concatenate([pen.ia, zero]), st.ia)
    ib = jnp.where(inside, jnp.concatenate([pen.ib, zero]), st.ib)
    lam = jnp.where(inside, jnp.concatenate([pen.lam, jnp.zeros(1, pen.lam.dtype)]), st.lam)
    return result, ia, ib, lam
