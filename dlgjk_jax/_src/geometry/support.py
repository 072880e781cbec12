"""Convex shapes as GJK reads them: a point set, or a hull posed by a rigid motion.

GJK (`gjk_distance.py`) reads a shape through five operations, all here: its support
point in a direction (paper Eq. 11; `difference_support` for the pair's difference),
its vertices at given indices, its vertex mean, a bound on its largest coordinate
magnitude (for the default tolerance) and whether its data are finite. A shape is either

  * an (n, 3) array of points, metres, in the frame GJK iterates in; or
  * a `Posed` hull: the points `rot @ local_j + trans - centre` of an (n, 3) vertex
    table `local` given in the collider's own frame.

For a `Posed` hull the support point is sought in the hull's own frame: the direction
is rotated into it (9 products), the n scores are taken on the local vertices, and only
the chosen vertex is posed. Posing every vertex first costs 9 n products per query and
writes the n posed points; GJK reads each shape at 4 support points on average (the
first and about 3 iterations on the shipped robots), so the posing was about 40 % of
the arithmetic on the vertices. The native kernel does the same (`native/gjk_math.h`,
`support`). Both forms of a shape give the same support index in exact arithmetic, so
GJK's iterations are those of the posed points, to rounding.

`pose_points` is the one posing rule of the package: the broadphase, both kernels and
the differentiable recomputations pose with it.
"""

from __future__ import annotations

from typing import NamedTuple, Union

import jax
import jax.numpy as jnp


class Posed(NamedTuple):
    """A hull in its own frame and its pose: points `rot @ local_j + trans - centre`."""

    local: jax.Array
    """(n, 3) vertices in the collider's frame, metres (padding by repeats is harmless)."""
    rot: jax.Array
    """(3, 3) rotation, collider frame to world."""
    trans: jax.Array
    """(3,) translation, metres, world frame."""
    centre: jax.Array
    """(3,) point subtracted after posing, metres: GJK's recentred frame (`constants`)."""
    mean: jax.Array
    """(3,) mean of `local`, metres."""
    radius: jax.Array
    """() metres, >= the largest distance of a vertex of `local` from `mean`."""


Shape = Union[jax.Array, Posed]


def spread(local: jax.Array) -> tuple[jax.Array, jax.Array]:
    """((..., 3) vertex mean, (...) radius about it), metres, of (..., n, 3) vertex
    tables: `Posed`'s `mean` and `radius` (for a hull table, once per collider)."""
    mean = jnp.mean(local, -2)
    radius = jnp.sqrt(jnp.max(jnp.sum((local - mean[..., None, :]) ** 2, -1), -1))
    return mean, radius


def posed(local, rot, trans, mean=None, radius=None) -> Posed:
    """A `Posed` hull in world coordinates (`centre` 0), with the `spread` of the (n, 3)
    `local` vertices computed here unless given (callers that pose one table many times
    compute it once per collider)."""
    if mean is None or radius is None:
        mean, radius = spread(local)
    return Posed(local, rot, trans, jnp.zeros_like(trans), mean, radius)


def pose_points(local: jax.Array, rot: jax.Array, trans: jax.Array) -> jax.Array:
    """(..., n, 3) points `rot @ p + trans`, metres, for local points (..., n, 3), rot
    (..., 3, 3) and trans (..., 3) (broadcast-and-sum: fuses across batches on CPU). The
    one posing rule: `checking.colliders` poses with it too, so both kernels and the
    broadphase see the same float numbers."""
    return jnp.sum(local[..., :, None, :] * rot[..., None, :, :], -1) + trans[..., None, :]


def _place(shape: Posed, local: jax.Array) -> jax.Array:
    """(k, 3) points of the shape's frame for (k, 3) local ones: posed, then recentred."""
    return pose_points(local, shape.rot, shape.trans) - shape.centre[None]


def _scan(points: jax.Array, direction: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(index, (3,) point) of the point of largest score <point, direction>; the point is
    selected by a one-hot sum, not a gather."""
    score = points[:, 0] * direction[0] + points[:, 1] * direction[1] + points[:, 2] * direction[2]
    j = jnp.argmax(score).astype(jnp.int32)
    pick = jnp.arange(points.shape[0]) == j
    return j, jnp.sum(jnp.where(pick[:, None], points, 0.0), 0)


def support(shape: Shape, direction: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(index, (3,) point) of the shape's support point in `direction` (3,) (paper
    Eq. 11), the point in the shape's frame; for a `Posed` hull found in its own frame
    (`rot^T direction`), only the chosen vertex posed."""
    if not isinstance(shape, Posed):
        return _scan(shape, direction)
    rot, d = shape.rot, direction
    local_d = rot[0] * d[0] + rot[1] * d[1] + rot[2] * d[2]  # rot^T d
    j, p = _scan(shape.local, local_d)
    return j, _place(shape, p[None])[0]


def difference_support(a: Shape, b: Shape, direction: jax.Array):
    """(index into A, index into B, (3,) point) of the support point of the Minkowski
    difference C = A - B in `direction` (3,): s_A(d) - s_B(-d) (paper Eqs. 11-12), the
    point GJK and EPA add."""
    (ja, pa), (jb, pb) = support(a, direction), support(b, -direction)
    return ja, jb, pa - pb


def vertices(shape: Shape, index: jax.Array) -> jax.Array:
    """(k, 3) vertices at the (k,) indices, in the shape's frame; differentiable in the
    shape's data."""
    if not isinstance(shape, Posed):
        return shape[index]
    return _place(shape, shape.local[index])


def mean(shape: Shape) -> jax.Array:
    """(3,) vertex mean, in the shape's frame (posing is affine: the posed mean)."""
    if not isinstance(shape, Posed):
        return jnp.mean(shape, 0)
    return _place(shape, shape.mean[None])[0]


def scale(shape: Shape) -> jax.Array:
    """() metres, >= the largest coordinate magnitude of the shape's points: exact for a
    point array; for a `Posed` hull the bound |row_i of rot| radius + |posed mean_i|
    (Cauchy-Schwarz on each row), which is <= 1 m wherever the native kernel's fast
    proof finds the same, so both then take the same default tolerance."""
    if not isinstance(shape, Posed):
        return jnp.max(jnp.abs(shape))
    rows = jnp.sqrt(jnp.sum(shape.rot**2, -1))
    return jnp.max(rows * shape.radius + jnp.abs(mean(shape)))


def finite(shape: Shape) -> jax.Array:
    """() bool: every number the shape's points are made of is finite."""
    if not isinstance(shape, Posed):
        return jnp.all(jnp.isfinite(shape))
    parts = (shape.local, shape.rot, shape.trans, shape.centre)
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in parts]))


def recentred(shape: Shape, c: jax.Array) -> Shape:
    """The shape in the frame whose origin is the point `c` (3,), gradients stopped."""
    if not isinstance(shape, Posed):
        return jax.lax.stop_gradient(shape - c[None])
    return jax.tree.map(jax.lax.stop_gradient, shape._replace(centre=shape.centre + c))
