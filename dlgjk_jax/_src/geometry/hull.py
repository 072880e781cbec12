"""Convex colliders with a bounded vertex count that never shrink the shape.

GJK's cost grows with the vertex count of its point sets (each support query, paper
Eq. 11, is an argmax over them), and padded batches need one fixed count. A collision
mesh of a real robot (URDF) has hundreds to thousands of vertices; `bounded_hull`
replaces its convex hull by a polytope of at most `max_vertices` vertices that
*contains* it, so a collision of the original shapes is never missed: every "free"
verdict on the simplified colliders is free for the originals.

Construction (an outer approximation by supporting half-spaces): start from the
6 supporting planes normal to the principal axes (an oriented bounding box, so the
intersection is bounded); then, greedily, add the original hull facet that cuts off
the polytope vertex lying farthest outside the original hull, while the vertex count
stays within the bound. Every plane is a supporting plane of the original points
(pushed out by `OUTWARD_REL`, so rounding cannot cut a point off), hence the
intersection contains them. A polytope cut by m planes has at most 2m - 4 vertices.

Primitives of URDF (`box`, `cylinder`, `sphere`) become circumscribed polytopes the
same way: `box_points`, `cylinder_points`, `sphere_points`. All lengths in metres.
Runs once, in NumPy and scipy's Qhull, when a robot is loaded.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection

MAX_VERTICES = 256
"""Default vertex bound of one collider. The native kernel scans each collider's own
vertices (not the padding of a table whose widest collider has more), so only the
colliders that need many pay for them; at 256 most link meshes of the example robots
are their exact hulls (Talos: 1.4 mm added at the 90th percentile, 10.4 mm at 64). The
pure-JAX kernel scans the padded table: pass `max_vertices=64` there when speed matters
more than tightness."""
OUTWARD_REL = 1e-9
"""Supporting planes are pushed out by this fraction of the shape's diameter, so that
floating-point rounding of the polytope's vertices cannot cut an original point off."""
FLAT_RTOL = 1e-6
"""A point set whose smallest principal extent is below this fraction of its largest is
flat (coplanar, collinear, or scaled to zero): it has no volume and no 3-D hull."""
MAX_LENGTH_M = 1e3
"""No collider dimension or coordinate of a robot exceeds 1 km: larger values are an
error of the file (a wrong unit, a typo), and float32 GJK loses its resolution there."""


def check_lengths(values, what: str) -> np.ndarray:
    """`values` as float64, if all finite and within +-`MAX_LENGTH_M`, else ValueError.

    Args:
      values: lengths or coordinates, metres (any shape).
      what: how the error names them ("box size", "collider points").
    """
    arr = np.asarray(values, np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite numbers, got {_first_bad(arr, ~np.isfinite(arr))}")
    if np.any(np.abs(arr) > MAX_LENGTH_M):
        bad = _first_bad(arr, np.abs(arr) > MAX_LENGTH_M)
        raise ValueError(f"{what}: {bad} m exceeds {MAX_LENGTH_M:g} m (wrong unit?)")
    return arr


def _first_bad(arr: np.ndarray, bad: np.ndarray) -> str:
    return repr(float(arr.reshape(-1)[np.flatnonzero(bad.reshape(-1))[0]]))


def check_solid(points: np.ndarray) -> None:
    """Raise ValueError if (n, 3) `points` are fewer than 4 or flat (`FLAT_RTOL`)."""
    if len(points) < 4:
        raise ValueError(f"a 3-D convex collider needs at least 4 points, got {len(points)}")
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if not singular[-1] > FLAT_RTOL * singular[0]:
        raise ValueError(
            "the points are flat (coplanar or collinear, or scaled to zero): "
            "the collider has no volume"
        )


def bounded_hull(points, *, max_vertices: int = MAX_VERTICES) -> np.ndarray:
    """Vertices of a convex polytope that contains conv(points), at most `max_vertices`.

    Args:
      points: (n, 3) points, metres; at least 4, not coplanar.
      max_vertices: bound on the result's vertex count (>= 8).

    Returns:
      (m, 3) float64 vertices, m <= max_vertices: the hull vertices of `points`
      themselves when there are few enough, else the outer approximation described
      in the module docstring.

    Raises:
      ValueError: `max_vertices` < 8, or the points are too few, flat, not finite or
        beyond `MAX_LENGTH_M`.
    """
    return containing_hull(points, max_vertices=max_vertices, measure=False)[0]


def containing_hull(points, *, max_vertices: int = MAX_VERTICES,
                    measure: bool = True) -> tuple[np.ndarray, float]:  # fmt: skip
    """`bounded_hull(points)` and how much it adds: (vertices (m, 3), metres >= 0), the
    second the Hausdorff distance of the polytope from conv(points) (`added_distance`;
    0.0 when the hull's own vertices are few enough to be the result; NaN unmeasured,
    `measure=False`)."""
    if max_vertices < 8:
        raise ValueError(f"max_vertices must be >= 8 (the bounding box), got {max_vertices}")
    pts = check_lengths(points, "collider points").reshape(-1, 3)
    check_solid(pts)
    if len(pts) > MAX_QHULL_POINTS:  # a huge mesh: planes from a sample's hull
        sample = ConvexHull(_sample_with_extremes(pts, MAX_QHULL_POINTS))
        vertices = _outer_polytope(sample, pts, max_vertices)
        # the sample's hull lies inside the points' hull: an upper bound on the distance
        return vertices, _hull_distance(vertices, sample) if measure else float("nan")
    qhull = ConvexHull(pts)
    own = pts[np.sort(qhull.vertices)]
    if len(own) <= max_vertices:
        return own, 0.0
    vertices = _outer_polytope(qhull, own, max_vertices)
    return vertices, _hull_distance(vertices, qhull) if measure else float("nan")


def _outer_polytope(qhull: ConvexHull, vertices: np.ndarray, max_vertices: int) -> np.ndarray:
    """The greedy outer approximation (module docstring) of the (n, 3) `vertices`, with
    candidate planes from the facets of `qhull` (their hull, or a sample's)."""
    center = vertices.mean(0)
    local = vertices - center
    diameter = 2 * np.linalg.norm(local, axis=1).max()
    pad = OUTWARD_REL * diameter

    def support(normals):
        return (local @ normals.T).max(0) + pad

    # Candidate planes: the hull's facets, at most MAX_CANDIDATE_FACETS of them (a
    # million-triangle mesh has a million). Their offsets come from Qhull's facet
    # equations and serve only to pick planes; every plane of the result gets its
    # exact support over all points (`support`), which alone makes containment.
    facets, offsets = _candidate_facets(qhull.equations)
    facet_support = -offsets - facets @ center + pad
    axes = np.linalg.svd(local, full_matrices=False)[2]  # principal axes (rows)
    normals = np.concatenate([axes, -axes])  # the oriented bounding box
    offsets = support(normals)  # one matrix product per plane, never repeated
    best = _polytope(normals, offsets)
    batch = 8  # planes added per step while far from the bound (one near it)
    while True:
        # Distance of each polytope vertex outside the original hull (its worst facet).
        outside = best @ facets.T - facet_support[None]
        worst_facet, worst = outside.argmax(1), outside.max(1)
        if worst.max() <= pad:
            break  # the polytope is the original hull (up to the padding)
        # the worst facets of the vertices farthest out, one plane each, distinct
        order = np.argsort(-worst)
        chosen = list(dict.fromkeys(worst_facet[order[worst[order] > pad]].tolist()))
        step = max(1, min(batch, (max_vertices - len(best)) // 4))
        planes = facets[chosen[:step]]
        added = support(planes)
        # A sample's facet (a huge mesh) can sit inside the points' support: from now on
        # measure against the plane as added, or the same facet is picked forever.
        facet_support[chosen[:step]] = added + pad
        trial, trial_offsets = np.concatenate([normals, planes]), np.append(offsets, added)
        candidate = _polytope(trial, trial_offsets)
        if len(candidate) > max_vertices:
            if step == 1:
                break
            batch = 1  # near the bound: one plane at a time
            continue
        normals, offsets, best = trial, trial_offsets, candidate
    return best + center


MAX_QHULL_POINTS = 50_000
"""Above this many points (a million-triangle mesh), the candidate planes come from the
hull of a sample of them (and their extreme points); each plane still gets its exact
support over all points, so the result still contains every point."""
MAX_CANDIDATE_FACETS = 20_000
"""Hull facets the greedy construction chooses planes from (evenly spaced beyond it)."""


def added_distance(vertices, points) -> float:
    """Hausdorff distance, metres, of conv(vertices) from conv(points) when the first
    contains the second: the largest distance of a point of the polytope from the
    original hull. The distance to a convex set is a convex function, so its maximum
    over the polytope is at one of its (m, 3) `vertices`; each vertex's distance is the
    smallest of its distances to the triangles of the hull of the (n, 3) `points`
    (exact closed forms, float64)."""
    return _hull_distance(np.asarray(vertices, np.float64), ConvexHull(np.asarray(points, float)))


def _hull_distance(vertices: np.ndarray, qhull: ConvexHull) -> float:
    """`added_distance` from a Qhull hull: the nearest point of a convex polytope to an
    outside point lies on a facet whose plane the point is outside of, so each vertex
    outside is measured against those triangles only."""
    planes = vertices @ qhull.equations[:, :3].T + qhull.equations[:, 3]  # (m, t)
    triangles = qhull.points[qhull.simplices]  # (t, 3, 3)
    worst = 0.0
    for k in np.flatnonzero(planes.max(1) > 0):
        seen = triangles[planes[k] > 0]
        worst = max(worst, float(_point_triangle_distances(vertices[k : k + 1], seen).min()))
    return worst


def _point_triangle_distances(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(n, t) distances, metres, of (n, 3) points from (t, 3, 3) triangles: the closest
    point by the triangle's Voronoi regions (vertex, edge, face; Ericson, *Real-Time
    Collision Detection*, 5.1.5)."""
    a, b, c = (tri[None, :, k] for k in range(3))
    x = p[:, None]
    ab, ac = b - a, c - a
    d1, d2 = _dots(ab, x - a), _dots(ac, x - a)
    d3, d4 = _dots(ab, x - b), _dots(ac, x - b)
    d5, d6 = _dots(ab, x - c), _dots(ac, x - c)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        total = va + vb + vc
        near = a + ab * (vb / total)[..., None] + ac * (vc / total)[..., None]  # the face
        regions = (  # later entries win: vertices, then edges, over the face
            ((va <= 0) & (d4 >= d3) & (d5 >= d6), b + (c - b) * _ratio(d4 - d3, d5 - d6)),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * (d2 / (d2 - d6))[..., None]),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * (d1 / (d1 - d3))[..., None]),
            ((d6 >= 0) & (d5 <= d6), c),
            ((d3 >= 0) & (d4 <= d3), b),
            ((d1 <= 0) & (d2 <= 0), a),
        )  # fmt: skip
        for mask, point in regions:
            near = np.where(mask[..., None], point, near)
    return np.linalg.norm(x - near, axis=-1)


def _ratio(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., 1) x / (x + y): where the closest point splits the edge from b to c."""
    return (x / (x + y))[..., None]


def _dots(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", u, v)


def _sample_with_extremes(points: np.ndarray, n: int) -> np.ndarray:
    """(<= n + 26, 3): a fixed-seed sample of `points` and their extreme points in the
    26 directions of a cube's faces, edges and corners."""
    rng = np.random.default_rng(0)
    dirs = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)], float)
    dirs = dirs[np.any(dirs != 0, axis=1)]
    extremes = [np.argmax(points @ d) for d in dirs]  # one pass each, no (n, 26) product
    picked = rng.choice(len(points), n, replace=False)
    return points[np.union1d(picked, extremes)]


def _candidate_facets(equations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals (f, 3), offsets (f,)) of distinct facet planes of a Qhull hull
    (`normal @ x + offset <= 0` inside), f <= `MAX_CANDIDATE_FACETS`."""
    _, first = np.unique(np.round(equations[:, :3], 9), axis=0, return_index=True)
    first = np.sort(first)
    if len(first) > MAX_CANDIDATE_FACETS:
        first = first[np.linspace(0, len(first) - 1, MAX_CANDIDATE_FACETS).astype(int)]
    return equations[first, :3], equations[first, 3]


def _polytope(normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Vertices of {x : normals @ x <= offsets}, a bounded polytope around the origin."""
    halfspaces = np.concatenate([normals, -offsets[:, None]], axis=1)
    corners = HalfspaceIntersection(halfspaces, np.zeros(3)).intersections
    return corners[ConvexHull(corners).vertices]


def box_points(size) -> np.ndarray:
    """(8, 3) corners of a box centred at the origin; `size` (3,) edge lengths, metres."""
    half = check_lengths(size, "box size").reshape(3) / 2
    if not np.all(half > 0):
        raise ValueError(f"box size must be positive, got {size}")
    return np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * half


def cylinder_points(radius: float, length: float, *, sides: int = 16) -> np.ndarray:
    """(2 * sides, 3) vertices of a prism circumscribing a cylinder along z, centred at
    the origin (URDF's convention): a regular `sides`-gon whose edges touch the circle.
    It adds `radius * (1 / cos(pi / sides) - 1)` (its vertices' distance from the
    cylinder: 2 % of the radius at 16 sides, 0.5 % at 32)."""
    check_lengths([radius, length], "cylinder radius and length")
    if not (radius > 0 and length > 0):
        raise ValueError(f"cylinder radius and length must be positive, got {radius}, {length}")
    angle = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    r = radius / np.cos(np.pi / sides)  # circumradius of the polygon with apothem `radius`
    ring = np.stack([r * np.cos(angle), r * np.sin(angle)], -1)
    return np.concatenate(
        [np.c_[ring, np.full(sides, -length / 2)], np.c_[ring, np.full(sides, length / 2)]]
    )


def cylinder_sides(max_vertices: int) -> int:
    """Sides of the prism of a cylinder under a vertex bound: a quarter of it, 8 to 32
    (16 at the bound 64, 32 from 128 up)."""
    return int(min(32, max(8, max_vertices // 4)))


def sphere_points(radius: float, *, max_vertices: int = MAX_VERTICES) -> np.ndarray:
    """(m, 3) vertices, m <= max_vertices, of a polytope circumscribing a sphere centred
    at the origin: near-uniform (Fibonacci) points on the unit sphere, scaled so that
    their hull's nearest facet plane is at `radius` (pushed out by `OUTWARD_REL`): every
    facet then lies outside the sphere, so the hull contains it. With m vertices its
    triangles are about half as wide as the faces of a tangent-plane polytope of as many
    vertices, so it adds about half as much (about 1 % of the radius at 256)."""
    check_lengths(radius, "sphere radius")
    if not radius > 0:
        raise ValueError(f"sphere radius must be positive, got {radius}")
    n = max(8, int(max_vertices))
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    rxy = np.sqrt(1 - z**2)
    unit = np.stack([rxy * np.cos(phi), rxy * np.sin(phi), z], -1)
    nearest = -ConvexHull(unit).equations[:, 3].max()  # the nearest facet plane's distance
    return unit * (radius * (1 + OUTWARD_REL) / nearest)
