"""Bounding capsules: a broadphase lower bound on collider distances.

A capsule is the set of points within `radius` of a segment [p0, p1]; it is convex,
so a capsule that contains a collider's vertices contains its hull. For two
colliders inside capsules (a, b), `|seg_a - seg_b| - r_a - r_b` is a lower bound on
their distance; for the long links of real arms (Baxter's cylinders) it is far
tighter than the bounding sphere's `|m_a - m_b| - R_a - R_b`.

`fit_capsule` fits one in NumPy (principal axis of the vertices, the segment spans
their projections, the radius is the largest vertex-to-segment distance);
`segment_distance` is the JAX kernel for one segment pair (closest points of two
segments with clamping, as in Ericson, *Real-Time Collision Detection*, 5.1.9).
The computed closest points are feasible, so rounding can only make the computed
distance larger than the true one by the rounding of the parameters; callers
subtract `margin` (see `lower_bound`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

MARGIN_EPS = 256.0
"""Rounding allowance of `lower_bound`: MARGIN_EPS * eps * (|seg_a| + |seg_b| + scale)."""


def fit_capsule(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule containing `points`.

    Args:
      points: (n, 3) vertices, metres.

    Returns:
      (p0, p1, radius): segment ends (3,), (3,) and radius, metres; every point is
      within `radius` of the segment (float64, plus 1e-12 relative).
    """
    points = np.asarray(points, np.float64)
    mean = points.mean(0)
    axis = np.linalg.svd(points - mean, full_matrices=False)[2][0]
    t = (points - mean) @ axis
    p0, p1 = mean + t.min() * axis, mean + t.max() * axis
    radius = float(_point_segment(points, p0, p1).max())
    return p0, p1, radius * (1 + 1e-12) + 1e-15


def _point_segment(points: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """(n,) distances of points (n, 3) from the segment [p0, p1] (NumPy, float64)."""
    d = p1 - p0
    length2 = float(d @ d)
    s = np.zeros(len(points)) if length2 == 0 else np.clip((points - p0) @ d / length2, 0, 1)
    return np.linalg.norm(points - (p0 + s[:, None] * d), axis=1)


def segment_distance(p0: jax.Array, p1: jax.Array, q0: jax.Array, q1: jax.Array) -> jax.Array:
    """() distance between the segments [p0, p1] and [q0, q1] (each (3,), metres).

    Degenerate (point) segments are allowed.
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    c, b = d1 @ r, d1 @ d2
    tiny = jnp.finfo(p0.dtype).tiny
    safe_a, safe_e = jnp.maximum(a, tiny), jnp.maximum(e, tiny)
    denom = a * e - b * b
    # both segments proper: the unconstrained s (0 when parallel), t optimal for it;
    # where t leaves [0, 1], clamp it and take the s optimal for the clamped t
    s = jnp.where(denom > 0, jnp.clip((b * f - c * e) / jnp.maximum(denom, tiny), 0, 1), 0.0)
    t = (b * s + f) / safe_e
    s = jnp.where(
        t < 0,
        jnp.clip(-c / safe_a, 0, 1),
        jnp.where(t > 1, jnp.clip((b - c) / safe_a, 0, 1), s),
    )
    t = jnp.clip(t, 0, 1)
    # degenerate segments (points)
    s = jnp.where(a > 0, jnp.where(e > 0, s, jnp.clip(-c / safe_a, 0, 1)), 0.0)
    t = jnp.where(e > 0, jnp.where(a > 0, t, jnp.clip(f / safe_e, 0, 1)), 0.0)
    return jnp.linalg.norm(p0 + s * d1 - (q0 + t * d2))


def lower_bound(
    seg_a: jax.Array, radius_a: jax.Array, seg_b: jax.Array, radius_b: jax.Array, scale
) -> jax.Array:
    """() lower bound on the distance of two colliders in capsules, metres (may be < 0).

    Args:
      seg_a: (2, 3) posed segment ends of capsule a; seg_b likewise.
      radius_a: () radius of a; radius_b likewise.
      scale: largest |coordinate| of the scene, metres (sets the rounding margin).
    """
    eps = jnp.finfo(seg_a.dtype).eps
    length = jnp.linalg.norm(seg_a[1] - seg_a[0]) + jnp.linalg.norm(seg_b[1] - seg_b[0])
    margin = MARGIN_EPS * eps * (length + scale)
    return segment_distance(seg_a[0], seg_a[1], seg_b[0], seg_b[1]) - radius_a - radius_b - margin
