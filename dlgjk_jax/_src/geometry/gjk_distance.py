"""A fixed-iteration, differentiable GJK distance for one pair of convex point sets.

The kernel `gjk(points_a, points_b)` works on one pair; batch it with `jax.vmap`
(as `checking/exact.py` does). It follows Gilbert, Johnson and Keerthi (IEEE J.
Robotics and Automation 4(2), 1988) and the paper's section 3: the distance
between convex hulls A and B is the norm of the point of the Minkowski difference
C = A - B nearest the origin (paper Eqs. 7-10), found by growing simplices of
support points (Eqs. 11-12).

Sub-algorithm. The simplex (at most four vertices) keeps the newest support point
as vertex 0. In exact arithmetic the point of the grown simplex nearest the origin
lies on a face holding that point (Gilbert et al. 1988), so only the 8 faces
holding vertex 0 -- the vertex, 3 edges, 3 triangles and the tetrahedron -- are
tried (not all 15): the origin is projected onto each face's affine hull with
closed-form barycentric coordinates (Cramer's rule, i.e. ratios of signed
lengths, areas and volumes, as in Montanari, Petrinic and Barbieri, ACM TOG
36(3), 2017), and the nearest projection whose barycentric coordinates are all
positive is kept. Faces whose Gram determinant is tiny relative to their edge
lengths (duplicate, collinear or coplanar vertices) are skipped rather than
solved; vertex 0 is always a valid candidate, so a degenerate simplex never yields
NaN. Where rounding puts the true nearest point on a face without vertex 0, the
point found is still a point of C: the certificate below holds, and a stall ends
as "not converged". Branch-free, so it vmaps without divergence.

Search direction. In exact arithmetic the next support point is sought in -v, v the
nearest point found. In float32, v = lam @ vertices carries the rounding of the
vertices (eps * |vertex|, vertices ~0.5 m from the origin of C), which near contact
(|v| ~ 1e-5 m) tilts its direction by eps |vertex| / |v| ~ 1e-3 rad; times the size of
a face of C that opens the duality gap by ~1e-4 m, so such pairs cycled or stopped
without a usable bound. The direction u is therefore taken from the face itself: the
plane's normal for a triangle (relative error eps / sin of its angle at vertex 0), v
projected once more off the edge for an edge, the vertex for a vertex; u equals v in
exact arithmetic, so GJK's iteration is unchanged.

Shapes. `gjk` and `gjk_batch` take point sets; `init`, `step`, `finish` and
`constants` also take hulls posed by a rigid motion (`support.Posed`), whose support
points are found in the hull's own frame without posing every vertex (`support.py`).

Frame. The iterations run on the points minus `centre` (the midpoint of the two sets'
first points), so float rounding of the support products scales with the pair's size
and gap, not with its distance from the world origin; `finish` adds it back to the
witness points. The default tolerance is taken in that frame too, so neither the
stopping rule nor the distance error it allows grows with the pair's distance from the
world origin (a pair 600 m out would otherwise stop with 64 eps * 600 m = 4.6 mm of gap
in float32).

Certificate. For any direction u and the support point w of C in direction -u,
every c in C has |c| >= <u, c>/|u| >= <u, w>/|u|. The running maximum of that
quantity is returned as `distance_lower_bound`; it is valid whatever the
sub-algorithm did, so a positive lower bound proves separation. `converged` is
set when the duality gap |v| - <u, w>/|u| is within `tolerance` plus
`RELATIVE_GAP_EPS * eps * |v|` (GJK 1988's relative criterion, 6.1e-5 in float32,
so distances are within 5e-5 m + 1e-4 d of the true ones), when the support point
is already on the nearest face (float32 rounding of the support products would
otherwise stall the gap near 1e-5 m on metre-scale shapes), or when the origin is
enclosed. Non-convergence within `iterations` is reported, never hidden, and so is
an overflow (shapes some 1e19 m apart in float32): `converged` False, bound 0.

Gradients. The iteration picks vertex *indices* and weights under
`stop_gradient`; the nearest point is then recomputed from the input coordinates
with the final weights, so `jax.grad` of `distance` is the envelope-theorem gradient
(lambda_i * v / |v| on the support points) wherever the closest points are unique,
and finite (zero) where the shapes overlap.
"""

from __future__ import annotations

from itertools import combinations
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import support as shapes
from .support import Shape

DEFAULT_ITERATIONS = 32
"""Upper bound on GJK iterations; polytopes of a few dozen vertices need < 15."""
MAX_ITERATIONS = 2**16
"""The largest iteration bound (GJK's or EPA's) a caller may set: EPA's polytope grows
with its bound (the native kernel's `kMaxIterations`)."""
MIN_BLOCK = 256
"""Smallest compaction block of `gjk_batch` (per-block overhead on small batches)."""
TOLERANCE_EPS = 64.0
"""Default `tolerance` = TOLERANCE_EPS * machine epsilon * largest |coordinate|."""
RELATIVE_GAP_EPS = 512.0
"""The gap may also be RELATIVE_GAP_EPS * eps * |v| (6.1e-5 |v| in float32, 1.1e-13 |v|
in float64): distances are then within that fraction, and the lower bound stays
certified whatever the gap."""


class GJKResult(NamedTuple):
    """Result of one GJK query (add leading axes when vmapped)."""

    distance: jax.Array
    """() distance between the hulls, metres (0 when they touch or overlap)."""
    distance_lower_bound: jax.Array
    """() certified lower bound on the distance (duality gap), metres, >= 0."""
    point_a: jax.Array
    """(3,) witness point on hull A nearest B."""
    point_b: jax.Array
    """(3,) witness point on hull B nearest A."""
    converged: jax.Array
    """() bool: duality gap within tolerance, or origin enclosed."""
    iterations: jax.Array
    """() int32 iterations used."""


def default_tolerance(points_a: Shape, points_b: Shape) -> jax.Array:
    """TOLERANCE_EPS * eps * max(1 m, largest coordinate magnitude), metres (float
    rounding of the support products), for shapes already in the pair's frame
    (`centre` subtracted, as `constants` does); for a posed hull the magnitude is
    `support.scale`'s bound."""
    scale = jnp.maximum(shapes.scale(points_a), shapes.scale(points_b))
    eps = jnp.finfo(scale.dtype).eps
    return TOLERANCE_EPS * eps * jnp.maximum(scale, 1.0)


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _safe_div(num, den, ok):
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def nearest_on_simplex(vertices: jax.Array, mask: jax.Array):
    """Point nearest the origin on the faces of a simplex that hold its vertex 0.

    The 8 faces holding vertex 0 -- the vertex, 3 edges, 3 triangles and the
    tetrahedron -- are tried, unrolled component by component (XLA fuses the
    arithmetic into a few loops over the batch); see the module docstring.

    Args:
      vertices: (4, 3) simplex vertices (points of C = A - B); vertex 0 is the newest
        support point (or the first vertex of the final face) and is always active.
      mask: (4,) bool, which vertices are active (`mask[0]` is True).

    Returns:
      (lam, v, member): (4,) barycentric weights (0 for inactive vertices), (3,) the
      nearest point v = lam @ vertices, (4,) bool vertices of the face it lies on.
    """
    dtype = vertices.dtype
    eps = jnp.finfo(dtype).eps
    rtol = 16 * eps
    p = [tuple(vertices[i, c] for c in range(3)) for i in range(4)]
    m = [mask[i] for i in range(4)]
    zero, one = jnp.zeros((), dtype), jnp.ones((), dtype)
    sq = [_dot(pi, pi) for pi in p]
    e = [None] + [_sub(p[j], p[0]) for j in range(1, 4)]  # edges from vertex 0
    ee = [None] + [_dot(e[j], e[j]) for j in range(1, 4)]
    r = tuple(-x for x in p[0])  # vertex 0 -> origin
    lams, d2s, oks, dims = [[one, zero, zero, zero]], [sq[0]], [m[0]], [0]
    dirs = [p[0]]
    for j in range(1, 4):  # edges (0, j): origin projected onto the line
        ok = m[j] & (ee[j] > rtol * (sq[0] + sq[j]))
        t = _safe_div(_dot(r, e[j]), ee[j], ok)
        ok = ok & (t > 0) & (t < 1)
        pt = tuple(p[0][c] + t * e[j][c] for c in range(3))
        # pt has the rounding of p0 (eps |p0|, large against |pt| near contact); one
        # projection step makes the search direction perpendicular to the edge again.
        s = _safe_div(_dot(pt, e[j]), ee[j], ok)
        dirs.append(tuple(pt[c] - s * e[j][c] for c in range(3)))
        weights = [1 - t, zero, zero, zero]
        weights[j] = t
        lams.append(weights)
        d2s.append(_dot(pt, pt))
        oks.append(ok)
        dims.append(1)
    for j, k in combinations(range(1, 4), 2):  # triangles (0, j, k): onto the plane
        n = _cross(e[j], e[k])
        nn = _dot(n, n)
        ok = m[j] & m[k] & (nn > rtol * ee[j] * ee[k])
        # Cramer's rule with signed areas: (n . (r x e_k), n . (e_j x r)) / |n|^2.
        lj = _safe_div(_dot(n, _cross(r, e[k])), nn, ok)
        lk = _safe_div(_dot(n, _cross(e[j], r)), nn, ok)
        ok = ok & (lj > 0) & (lk > 0) & (lj + lk < 1)
        h = _safe_div(_dot(p[0], n), nn, ok)  # plane distance^2 = <p0, n>^2 / |n|^2
        # The search direction is the plane's normal (relative error eps / sin of the
        # angle at vertex 0), not lam @ vertices (error eps |p0|, which near contact
        # tilts it by eps |p0| / d and, times the face's size, opens the duality gap).
        dirs.append(tuple(h * n[c] for c in range(3)))
        weights = [1 - lj - lk, zero, zero, zero]
        weights[j], weights[k] = lj, lk
        lams.append(weights)
        d2s.append(h * _dot(p[0], n))
        oks.append(ok)
        dims.append(2)
    c23 = _cross(e[2], e[3])
    vol = _dot(e[1], c23)
    ok = m[1] & m[2] & m[3] & (vol * vol > rtol * rtol * ee[1] * ee[2] * ee[3])
    mu1 = _safe_div(_dot(r, c23), vol, ok)
    mu2 = _safe_div(_dot(e[1], _cross(r, e[3])), vol, ok)
    mu3 = _safe_div(_dot(e[1], _cross(e[2], r)), vol, ok)
    ok = ok & (mu1 > 0) & (mu2 > 0) & (mu3 > 0) & (mu1 + mu2 + mu3 < 1)
    lams.append([1 - mu1 - mu2 - mu3, mu1, mu2, mu3])
    d2s.append(zero)
    dirs.append((zero, zero, zero))
    oks.append(ok)
    dims.append(3)

    # Ties within rounding go to the larger face: a valid face's nearest point is no
    # farther than its sub-faces' in exact arithmetic, and keeping the larger face
    # stops float32 from cycling on steep, nearly perpendicular faces.
    d2 = jnp.where(jnp.stack(oks), jnp.stack(d2s), jnp.inf)
    scale2 = jnp.max(jnp.stack(sq) * mask)
    best = jnp.argmin(d2 - jnp.asarray(dims, dtype) * (8 * eps) * scale2)
    lam = jnp.stack([jnp.stack(face) for face in lams])[best]
    direction = jnp.stack([jnp.stack(d) for d in dirs])[best]
    member = lam > 0
    member = jnp.where(jnp.any(member), member, mask)
    return lam, lam @ vertices, member, direction


class State(NamedTuple):
    """Loop state of one GJK query (it can be gathered and resumed).

    The simplex is kept in order: vertex 0 is the newest support point while the
    query runs, then the active vertices follow; once done, the active vertices are
    the final face, first.
    """

    i: jax.Array  # () int32 iterations done
    ia: jax.Array  # (4,) int32 simplex vertex indices into A
    ib: jax.Array  # (4,) int32 simplex vertex indices into B
    simplex: jax.Array  # (4, 3) simplex vertices a[ia] - b[ib]
    mask: jax.Array  # (4,) bool active simplex vertices
    lam: jax.Array  # (4,) barycentric weights of the nearest point found so far
    lower: jax.Array  # () running certified lower bound, metres
    overlap: jax.Array  # () bool origin enclosed / touching
    converged: jax.Array  # () bool
    done: jax.Array  # () bool converged or cycling


def init(a: Shape, b: Shape) -> State:
    """Loop state of one query: the support point of the centroid difference."""
    v0 = shapes.mean(a) - shapes.mean(b)
    ja, jb, w = shapes.difference_support(a, b, -v0)
    false = jnp.bool_(False)
    first = jnp.arange(4) == 0
    return State(
        i=jnp.int32(0),
        ia=jnp.where(first, ja, 0),
        ib=jnp.where(first, jb, 0),
        simplex=jnp.where(first[:, None], w, 0.0),
        mask=first,
        lam=first.astype(w.dtype),
        lower=jnp.zeros((), w.dtype),
        overlap=false,
        converged=false,
        done=false,
    )


def _reorder(x: jax.Array, to: jax.Array) -> jax.Array:
    """(4, ...) simplex entries moved by the (4, 4) bool matrix `to` (entry i goes to
    slot j where to[i, j]; slots nothing goes to get 0)."""
    to = to.reshape(to.shape + (1,) * (x.ndim - 1))
    return jnp.sum(jnp.where(to, x[:, None], 0), 0).astype(x.dtype)


def step(a: Shape, b: Shape, st: State, tol: jax.Array) -> State:
    """One GJK iteration (paper Eqs. 11-12) of one query on constant shapes
    (`constants`); callers stop iterating once `st.done`."""
    lam, v, member, u = nearest_on_simplex(st.simplex, st.mask)
    vv = jnp.dot(v, v)
    norm_v = jnp.sqrt(vv)
    uu = jnp.dot(u, u)
    u = jnp.where(uu > 0, u, v)  # the face's search direction (v in exact arithmetic)
    norm_u = jnp.sqrt(jnp.where(uu > 0, uu, vv))
    ja, jb, w = shapes.difference_support(a, b, -u)
    uw = _safe_div(jnp.dot(u, w), norm_u, norm_u > 0)  # <u, w> / |u|: certified bound
    lower = jnp.maximum(st.lower, uw)
    overlap = norm_v <= tol  # (not vv <= tol**2, which overflows for tol > 1.8e19)
    # v is the projection of the origin on the affine hull of the face `member`, so
    # <v, s> = |v|^2 for every s on it: a support point already on that face closes
    # the duality gap exactly (what is left of it is rounding).
    repeated = jnp.any(member & (st.ia == ja) & (st.ib == jb))
    rel = RELATIVE_GAP_EPS * jnp.finfo(vv.dtype).eps
    converged = overlap | repeated | (norm_v - uw <= tol + rel * norm_v)
    # A support point on the simplex but off the chosen face: rounding made the
    # sub-algorithm cycle. Stop; `converged` stays False (the bound still holds).
    cycling = jnp.any(st.mask & (st.ia == ja) & (st.ib == jb))
    done = converged | cycling
    # Next simplex: the new point w first (unless done), then the face's vertices.
    slot = jnp.cumsum(member) - 1 + jnp.where(done, 0, 1)
    to = member[:, None] & (slot[:, None] == jnp.arange(4)[None, :])
    grow = ~done
    new = grow & (jnp.arange(4) == 0)
    return State(
        i=st.i + 1,
        ia=jnp.where(new, ja, _reorder(st.ia, to)),
        ib=jnp.where(new, jb, _reorder(st.ib, to)),
        simplex=jnp.where(new[:, None], w, _reorder(st.simplex, to)),
        mask=jnp.arange(4) < jnp.sum(member) + grow,
        lam=_reorder(lam, to),
        lower=lower,
        overlap=overlap,
        converged=converged,
        done=done,
    )


def iterate(a: Shape, b: Shape, state: State, tol: jax.Array, until,
             free_tolerance=None) -> State:  # fmt: skip
    """GJK iterations (paper Eqs. 11-12) on constant shapes until `state.i == until`
    or the query is done. Check mode (`free_tolerance` given, metres): a query is also
    done, converged, once its certified lower bound exceeds `free_tolerance`; its
    verdict is then final and its distance only an upper bound."""

    def cond(st):
        return (st.i < until) & ~st.done

    def body(st):
        st = step(a, b, st, tol)
        if free_tolerance is None:
            return st
        free = ~st.overlap & (st.lower > free_tolerance)
        return st._replace(converged=st.converged | free, done=st.done | free)

    return jax.lax.while_loop(cond, body, state)


def finish(points_a: Shape, points_b: Shape, st: State) -> GJKResult:
    """Result from the final state, differentiable in the shapes: the nearest point
    is recomputed from the input coordinates with the final weights fixed (the
    envelope theorem: the weights' own derivative does not change the distance), in
    the pair's recentred frame (`centre`, as the iterations ran)."""
    lam = jax.lax.stop_gradient(st.lam)
    c = centre(points_a, points_b)
    near_a = lam @ (shapes.vertices(points_a, st.ia) - c[None])
    near_b = lam @ (shapes.vertices(points_b, st.ib) - c[None])
    v = near_a - near_b
    vv = jnp.dot(v, v)
    positive = (vv > 0) & ~st.overlap
    distance = jnp.where(positive, jnp.sqrt(jnp.where(positive, vv, 1.0)), 0.0)
    lower = jnp.where(st.overlap, 0.0, jnp.clip(st.lower, 0.0, None))
    # NaN or infinite input, or an overflow on the way (shapes some 1e19 m apart in
    # float32): nothing is certified.
    finite = shapes.finite(points_a) & shapes.finite(points_b)
    certain = finite & jnp.isfinite(vv) & jnp.isfinite(st.lower)
    return GJKResult(
        distance=jnp.where(finite, distance, jnp.nan),
        distance_lower_bound=jnp.where(certain, jax.lax.stop_gradient(lower), 0.0),
        point_a=near_a + c,
        point_b=near_b + c,
        converged=st.converged & certain,
        iterations=st.i,
    )


def gjk(
    points_a: jax.Array,
    points_b: jax.Array,
    *,
    iterations: int = DEFAULT_ITERATIONS,
    tolerance: float | jax.Array | None = None,
) -> GJKResult:
    """Distance between the convex hulls of two point sets (one pair; vmap to batch).

    Args:
      points_a: (n_a, 3) points of shape A, metres, n_a >= 1. Duplicates and interior
        points are allowed (padding by repeating a point is harmless).
      points_b: (n_b, 3) points of shape B, metres, cast to the dtype of `points_a`.
      iterations: static maximum number of GJK iterations, >= 1.
      tolerance: duality-gap tolerance in metres, finite and >= 0; default
        `default_tolerance`. A traced value that is negative or not finite gives
        `converged=False` and a zero lower bound.

    Returns:
      `GJKResult`; `distance` is differentiable w.r.t. both point sets.

    Raises:
      ValueError: a point array that is not (n, 3) with n >= 1, `iterations` < 1, or a
        concrete `tolerance` that is negative or not finite.

    References:
      Gilbert, Johnson, Keerthi 1988; Montanari et al. 2017 (see module docstring).
    """
    points_a, points_b = checked_points(points_a, points_b, batched=False)
    check_iterations(iterations)
    valid = tolerance_ok(tolerance)
    a, b, tol = constants(points_a, points_b, tolerance)
    res = finish(points_a, points_b, iterate(a, b, init(a, b), tol, iterations))
    return res._replace(
        distance_lower_bound=jnp.where(valid, res.distance_lower_bound, 0.0),
        converged=res.converged & valid,
    )


def checked_points(points_a, points_b, *, batched: bool) -> tuple[jax.Array, jax.Array]:
    """The two point arrays as float arrays of one dtype, shapes checked: (n, 3) each,
    or (M, n, 3) with one M when `batched`."""
    points_a = jnp.asarray(points_a)
    if not jnp.issubdtype(points_a.dtype, jnp.floating):
        points_a = points_a.astype(jnp.result_type(float))
    points_b = jnp.asarray(points_b, points_a.dtype)
    want = "(M, n, 3)" if batched else "(n, 3)"
    for name, x in (("points_a", points_a), ("points_b", points_b)):
        if x.ndim != 2 + batched or x.shape[-1] != 3 or x.shape[-2] < 1:
            raise ValueError(
                f"{name} must be a {want} array of points with n >= 1, got shape {x.shape}"
            )
    if batched and points_a.shape[0] != points_b.shape[0]:
        raise ValueError(
            f"points_a and points_b must hold the same number of shapes M, got "
            f"{points_a.shape[0]} and {points_b.shape[0]}"
        )
    return points_a, points_b


def check_iterations(iterations) -> None:
    """Refuses an iteration bound (GJK's or EPA's) that is not an int in [1,
    `MAX_ITERATIONS`]."""
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations must be an int >= 1, got {iterations!r}")
    if iterations > MAX_ITERATIONS:
        raise ValueError(f"iterations must be <= {MAX_ITERATIONS}, got {iterations!r}")


def tolerance_ok(tolerance) -> jax.Array:
    """() bool: `tolerance` is None or finite and >= 0 (a concrete bad one raises)."""
    if tolerance is None:
        return jnp.bool_(True)
    if not isinstance(tolerance, jax.core.Tracer):
        value = np.asarray(tolerance)
        if value.shape != () or not np.isfinite(value) or value < 0:
            raise ValueError(f"tolerance must be a finite number >= 0 (metres), got {tolerance!r}")
    tol = jnp.asarray(tolerance)
    return jnp.isfinite(tol) & (tol >= 0)


def centre(points_a: Shape, points_b: Shape) -> jax.Array:
    """(3,) midpoint of the two point sets' first points (a point of each hull), metres,
    gradient stopped: the origin of the frame GJK iterates in. Float rounding of the
    support points then scales with the pair's size and gap, not with its distance from
    the world origin (a pair 1 km out would otherwise carry eps * 1 km in every support
    product). Elementwise, not a mean: no reduction whose order a compiler may change,
    so every caller that poses the same points iterates on the same numbers."""
    first = jnp.zeros(1, jnp.int32)
    mid = 0.5 * shapes.vertices(points_a, first)[0] + 0.5 * shapes.vertices(points_b, first)[0]
    return jax.lax.stop_gradient(mid)


def constants(points_a: Shape, points_b: Shape, tolerance):
    """(a, b, tol): the shapes moved to the pair's frame (`centre`) and the tolerance,
    gradients stopped: what `init` and `step` read (the differentiable distance is
    recomputed by `finish`). The default tolerance is taken in the pair's frame, so it
    does not grow with the pair's distance from the world origin."""
    c = centre(points_a, points_b)
    a, b = shapes.recentred(points_a, c), shapes.recentred(points_b, c)
    if tolerance is None:
        tolerance = default_tolerance(a, b)
    tol = jax.lax.stop_gradient(jnp.asarray(tolerance, c.dtype))
    return a, b, tol


def gjk_batch(
    points_a: jax.Array,
    points_b: jax.Array,
    *,
    iterations: int = DEFAULT_ITERATIONS,
    first_stage: int = 5,
    bucket_divisor: int = 16,
) -> GJKResult:
    """`jax.vmap(gjk)` over a batch, in rounds over compact blocks of unfinished queries.

    A vmapped `while_loop` runs every lane until the slowest one is done, but most
    queries finish in a few iterations (mean about 3.2 on `four_arm`, maximum 10 to
    13 per batch). So the queries run in rounds: each round gathers the unfinished
    ones into blocks of `max(M // bucket_divisor, min(M, MIN_BLOCK))` (static size,
    as many blocks as needed; small enough to stay in cache) and gives each up to
    `first_stage` more iterations. One GJK loop body serves every round, so it is
    compiled once. Each query performs the same iterations as under `vmap(gjk)`, so
    the results are the same (up to float reassociation by the compiler).

    Args:
      points_a: (M, n_a, 3) points of the A shapes, metres.
      points_b: (M, n_b, 3) points of the B shapes, metres.
      iterations: static maximum number of GJK iterations per query.
      first_stage: static number of iterations per round.
      bucket_divisor: static; blocks hold `ceil(M / bucket_divisor)` queries (at least
        `min(M, MIN_BLOCK)`).

    Returns:
      `GJKResult` with a leading (M,) axis; differentiable like `gjk`.
    """
    points_a, points_b = checked_points(points_a, points_b, batched=True)
    check_iterations(iterations)
    return batched(points_a, points_b, iterations, first_stage, bucket_divisor)


def batched(shapes_a, shapes_b, iterations: int, first_stage: int = 5, bucket_divisor: int = 16,
            free_tolerance=None):  # fmt: skip
    """`gjk_batch`'s rounds on M shapes of either kind (`support.Shape` with a leading
    (M,) axis: (M, n, 3) points, or a `Posed` of (M, ...) fields), unchecked, in check
    mode where `free_tolerance` is given (`iterate`); its `GJKResult` has a leading
    (M,) axis."""
    m = jax.tree.leaves(shapes_a)[0].shape[0]
    a, b, tol = jax.vmap(lambda x, y: constants(x, y, None))(shapes_a, shapes_b)
    stage = max(1, min(first_stage, iterations))
    block = max(-(-m // bucket_divisor), min(m, MIN_BLOCK))

    def more(x, y, st, t):  # up to `stage` more iterations of one query
        return iterate(x, y, st, t, jnp.minimum(st.i + stage, iterations), free_tolerance)

    resume = jax.vmap(more)

    def unfinished(st):
        return ~st.done & (st.i < iterations)

    def take(tree, idx):
        return jax.tree.map(lambda x: x[idx], tree)

    def round_(st):
        return compacted_update(
            unfinished(st),
            block,
            st,
            lambda idx, s: resume(take(a, idx), take(b, idx), take(s, idx), tol[idx]),
        )

    state = jax.lax.while_loop(lambda st: jnp.any(unfinished(st)), round_, jax.vmap(init)(a, b))
    return jax.vmap(finish)(shapes_a, shapes_b, state)


def compacted_update(need: jax.Array, block: int, values, fn):
    """Recompute the entries of `values` where `need`, in compact fixed-size blocks.

    The entries to update are gathered into blocks of `block` indices (static size,
    as many blocks as there are needed entries, in a `while_loop`), so the work
    scales with the number of needed entries, not with M.

    Args:
      need: (M,) bool, entries to recompute.
      block: static block size.
      values: pytree of (M, ...) arrays; the other entries are kept.
      fn: `fn(idx, values)` -> pytree like `values` with leading axis (block,), the new
        values of entries `idx` (block,) (indices past the needed ones are padding and
        their results are dropped).

    Returns:
      `values` with the needed entries replaced.
    """
    m = need.shape[0]
    count = jnp.sum(need)
    n_blocks = -(-m // block)
    order = jnp.nonzero(need, size=n_blocks * block, fill_value=0)[0]

    def cond(carry):
        return carry[0] * block < count

    def body(carry):
        k, vals = carry
        idx = jax.lax.dynamic_slice(order, (k * block,), (block,))
        valid = (k * block + jnp.arange(block)) < count
        target = jnp.where(valid, idx, m)  # out-of-range index: dropped
        new = fn(idx, vals)
        vals = jax.tree.map(lambda x, y: x.at[target].set(y, mode="drop"), vals, new)
        return k + 1, vals

    return jax.lax.while_loop(cond, body, (jnp.int32(0), values))[1]
