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

MAX_VERTICES = 64
"""Default vertex bound of one collider."""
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
    if max_vertices < 8:
        raise ValueError(f"max_vertices must be >= 8 (the bounding box), got {max_vertices}")
    pts = check_lengths(points, "collider points").reshape(-1, 3)
    check_solid(pts)
    if len(pts) > MAX_QHULL_POINTS:  # a huge mesh: planes from a sample's hull
        hull = ConvexHull(_sample_with_extremes(pts, MAX_QHULL_POINTS))
        vertices = pts
    else:
        hull = ConvexHull(pts)
        vertices = pts[np.sort(hull.vertices)]
        if len(vertices) <= max_vertices:
            return vertices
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
    facets, offsets = _candidate_facets(hull.equations)
    facet_support = -offsets - facets @ center + pad
    axes = np.linalg.svd(local, full_matrices=False)[2]  # principal axes (rows)
    normals = np.concatenate([axes, -axes])  # the oriented bounding box
    offsets = support(normals)  # one matrix product per plane, never repeated
    best = _polytope(normals, offsets)
    while True:
        # Distance of each polytope vertex outside the original hull (its worst facet).
        outside = best @ facets.T - facet_support[None]
        worst = np.unravel_index(np.argmax(outside), outside.shape)
        if outside[worst] <= pad:
            break  # the polytope is the original hull (up to the padding)
        plane = facets[worst[1]][None]
        trial, trial_offsets = np.concatenate([normals, plane]), np.append(offsets, support(plane))
        candidate = _polytope(trial, trial_offsets)
        if len(candidate) > max_vertices:
            break
        normals, offsets, best = trial, trial_offsets, candidate
    return best + center


MAX_QHULL_POINTS = 50_000
"""Above this many points (a million-triangle mesh), the candidate planes come from the
hull of a sample of them (and their extreme points); each plane still gets its exact
support over all points, so the result still contains every point."""
MAX_CANDIDATE_FACETS = 20_000
"""Hull facets the greedy construction chooses planes from (evenly spaced beyond it)."""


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
    the origin (URDF's convention): a regular `sides`-gon whose edges touch the circle."""
    check_lengths([radius, length], "cylinder radius and length")
    if not (radius > 0 and length > 0):
        raise ValueError(f"cylinder radius and length must be positive, got {radius}, {length}")
    angle = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    r = radius / np.cos(np.pi / sides)  # circumradius of the polygon with apothem `radius`
    ring = np.stack([r * np.cos(angle), r * np.sin(angle)], -1)
    return np.concatenate(
        [np.c_[ring, np.full(sides, -length / 2)], np.c_[ring, np.full(sides, length / 2)]]
    )


def sphere_points(radius: float, *, max_vertices: int = MAX_VERTICES) -> np.ndarray:
    """(m, 3) vertices, m <= max_vertices, of a polytope circumscribing a sphere centred
    at the origin: the intersection of the tangent half-spaces at near-uniform
    (Fibonacci) directions, whose number keeps the vertex count within the bound."""
    check_lengths(radius, "sphere radius")
    if not radius > 0:
        raise ValueError(f"sphere radius must be positive, got {radius}")
    n = (max_vertices + 4) // 2  # a simple polytope with n faces has 2n - 4 vertices
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    rxy = np.sqrt(1 - z**2)
    normals = np.stack([rxy * np.cos(phi), rxy * np.sin(phi), z], -1)
    return _polytope(normals, np.full(n, radius * (1 + OUTWARD_REL)))
