"""Convex pieces whose union contains a mesh: a concave link as a few colliders.

One convex hull of a concave link (a gripper's fingers, a torso shell, a pedestal)
covers the empty space inside its concavities, so a "collision" verdict can come with
centimetres of true clearance. `decompose` cuts the mesh into cells and takes one
containing hull per cell.

The cells have no corners. They are the slabs between planes normal to the mesh's first
principal axis, or the prisms between planes normal to its first two axes: every cell
C is an intersection of half-spaces whose boundary planes meet, if at all, in lines
(never three in a point).

Claim: for a compact solid A whose boundary lies in the mesh surface S (a closed
mesh), A ∩ C ⊆ conv(S ∩ C) for every such cell C; for an open mesh, S ∩ C ⊆
conv(S ∩ C) trivially. So the pieces conv(S ∩ C) together contain the solid, and a
body wholly inside the link, touching no triangle, still meets a piece.

Proof. A compact set K lies in the convex hull of its boundary (each point of K lies on
a line whose intersection with K is compact; that intersection's extreme points are
boundary points of K). The boundary of K = A ∩ C lies in (∂A ∩ C) ∪ (A ∩ ∂C), and
∂A ∩ C ⊆ S ∩ C. A point x of A ∩ ∂C lies on a face F of C (a plane, or a strip
between two parallel lines): A ∩ F is compact, so x is in the hull of its boundary
relative to F, which lies in (∂A ∩ F) ∪ (A ∩ ∂F); ∂F is empty or two lines, and A ∩ L
for a line L is compact with its end points in ∂A ∩ L. Every boundary point thus
reduces to points of ∂A ∩ C ⊆ S ∩ C. (A corner of C inside A would break the last
step: that is why the cells have none.)

S ∩ C is a union of convex polygons (triangles clipped by C); their vertices are (i)
mesh vertices in C, (ii) intersections of mesh edges with the cell's planes, (iii)
intersections of triangles with the cell's edge lines. `_cell_points` collects exactly
these (with a tolerance that only adds points of S), and `hull.containing_hull` of them
contains conv(S ∩ C). A flat or tiny piece is thickened by a box around its points.

How many cuts: `decompose` tries the `GRIDS` in order and keeps the first whose pieces
add at most `tolerance` to the surface they cover (`concavity`: the largest distance
from a piece's boundary, away from its cut planes, to the mesh surface, measured on
samples), else the one that adds least.

Checking pieces made elsewhere (a cache file): `covers` recomputes the points of S ∩ C
for the cells a `Decomposition` names (its frame, which must be orthonormal, and its
cuts) and requires each inside its cell's piece. That is the claim's premise, so pieces
that pass it contain the solid, whoever wrote them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from . import hull

GRIDS = ((1, 1), (2, 1), (3, 1), (2, 2), (4, 1), (3, 2), (4, 2))
"""(cuts along the first principal axis, along the second): the candidate cell grids, in
the order tried (fewest pieces first)."""
SURFACE_SAMPLES = 20_000
"""Points sampled on the mesh surface (by area, plus its vertices) to measure concavity."""


class Piece(NamedTuple):
    """One convex piece of a decomposed mesh."""

    points: np.ndarray
    """(m, 3) vertices, metres, m <= max_vertices."""
    added_m: float
    """Largest distance from the piece's outer boundary to the mesh surface, metres
    (sampled; see the module docstring)."""
    cell: tuple[int, int] = (0, 0)
    """(i, j): the cell of the grid it covers."""


class Decomposition(NamedTuple):
    """A mesh's cells and their pieces: what `covers` needs to check them."""

    mean: np.ndarray
    """(3,) origin of the principal frame, metres."""
    axes: np.ndarray
    """(3, 3) rows: the frame's axes (orthonormal), the cuts normal to the first two."""
    grid: tuple[int, int]
    """Cells along the first and the second axis."""
    pieces: list[Piece]
    """One per cell that holds some of the surface."""


def decompose(vertices, faces, *, tolerance: float, max_vertices: int = hull.MAX_VERTICES,
              grids=GRIDS) -> list[Piece]:  # fmt: skip
    """Convex pieces whose union contains the mesh (module docstring).

    Args:
      vertices: (n, 3) mesh vertices, metres.
      faces: (f, 3) integer triangles into `vertices`.
      tolerance: metres; the first grid whose pieces add at most this is kept.
      max_vertices: vertex bound of each piece (`hull.containing_hull`).
      grids: the cell grids to try (`GRIDS`).

    Returns:
      The pieces (one for the grid (1, 1): the single containing hull).
    """
    return decomposition(vertices, faces, tolerance=tolerance, max_vertices=max_vertices,
                         grids=grids).pieces  # fmt: skip


def decomposition(vertices, faces, *, tolerance: float, max_vertices: int = hull.MAX_VERTICES,
                  grids=GRIDS) -> Decomposition:  # fmt: skip
    """`decompose`, with the frame and the grid its pieces were cut in."""
    v = hull.check_lengths(vertices, "mesh vertices").reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    frame = _principal_frame(v)
    surface = _surface_tree(v, f)
    edges = _edges(f)
    best: tuple[float, Decomposition | None] = (np.inf, None)
    for grid in grids:
        pieces = _grid_pieces(v, f, edges, frame, grid, max_vertices, surface)
        worst = max(p.added_m for p in pieces)
        if best[1] is None or worst < best[0]:
            best = (worst, Decomposition(frame[0], frame[1], tuple(grid), pieces))
        if worst <= tolerance:
            break
    assert best[1] is not None, "no grids"
    return best[1]


def covers(vertices, faces, found: Decomposition) -> str | None:
    """Why the pieces of `found` may not contain the mesh's solid, or None when they do:
    the frame is orthonormal, the grid is one of at most 64 cells, and every point of
    S ∩ C (`_cell_points`: the claim's premise, module docstring) of every cell lies
    in that cell's piece, to 1e-9 of the mesh's extent.

    Args:
      vertices: (n, 3) mesh vertices, metres.
      faces: (f, 3) integer triangles into `vertices`.
      found: a decomposition of this mesh, from anywhere (a cache file).
    """
    v = hull.check_lengths(vertices, "mesh vertices").reshape(-1, 3)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    mean, axes = np.asarray(found.mean, np.float64), np.asarray(found.axes, np.float64)
    if mean.shape != (3,) or axes.shape != (3, 3) or not np.isfinite(axes).all():
        return "its frame is not a (3,) origin and (3, 3) axes"
    if not np.allclose(axes @ axes.T, np.eye(3), rtol=0, atol=1e-12):
        return "its axes are not orthonormal"
    grid = tuple(int(g) for g in found.grid)
    if len(grid) != 2 or min(grid) < 1 or grid[0] * grid[1] > 64:
        return f"its grid {found.grid} is not 1 to 64 cells"
    pieces = {tuple(int(c) for c in p.cell): np.asarray(p.points, np.float64) for p in found.pieces}
    s = (v - mean) @ axes.T
    lo, hi = s.min(0), s.max(0)
    cuts = [lo[k] + (hi[k] - lo[k]) * np.arange(1, grid[k]) / grid[k] for k in (0, 1)]
    tol = 1e-9 * float(np.max(hi - lo))
    edges = _edges(f)
    for i in range(grid[0]):
        for j in range(grid[1]):
            pts = _cell_points(s, f, edges, cuts, _cell_bounds(cuts, i, j), tol)
            if len(pts) == 0:
                continue
            if (i, j) not in pieces:
                return f"cell {(i, j)} holds some of the surface but has no piece"
            why = _outside(pts @ axes + mean if grid != (1, 1) else v, pieces[(i, j)], tol)
            if why:
                return f"cell {(i, j)}: {why}"
    return None


def _outside(points: np.ndarray, piece: np.ndarray, tol: float) -> str | None:
    """Why the (p, 3) `points` are not all in conv(`piece`) to `tol`, or None."""
    try:
        hull.check_solid(piece)
        equations = ConvexHull(piece).equations  # normal . x + offset <= 0 inside
    except (ValueError, QhullError) as err:
        return f"its piece is not a solid ({str(err).splitlines()[0]})"
    out = (points @ equations[:, :3].T + equations[:, 3]).max()
    return None if out <= tol else f"a point of the surface lies {out:.3g} m outside its piece"


def _edges(f: np.ndarray) -> np.ndarray:
    """(e, 2) the unique edges of the (f, 3) triangles."""
    return np.unique(np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), 1), axis=0)


def _principal_frame(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean (3,), axes (3, 3) rows: the principal axes, longest first)."""
    mean = v.mean(0)
    return mean, np.linalg.svd(v - mean, full_matrices=False)[2]


def _grid_pieces(v, f, edges, frame, grid, max_vertices, surface) -> list[Piece]:
    """The pieces of one grid of cells, each with its measured concavity (`edges`: the
    mesh's (e, 2) unique edges)."""
    mean, axes = frame
    s = (v - mean) @ axes.T  # mesh in the principal frame
    lo, hi = s.min(0), s.max(0)
    cuts = [lo[k] + (hi[k] - lo[k]) * np.arange(1, grid[k]) / grid[k] for k in (0, 1)]
    tol = 1e-9 * float(np.max(hi - lo))
    out = []
    for i in range(grid[0]):
        for j in range(grid[1]):
            cell = _cell_bounds(cuts, i, j)
            pts = _cell_points(s, f, edges, cuts, cell, tol)
            if len(pts) == 0:
                continue
            whole = grid == (1, 1)  # the mesh itself, not its round trip through the frame
            source = v if whole else _solid(pts, tol) @ axes + mean
            points, _ = hull.containing_hull(_solid(source, tol), max_vertices=max_vertices)
            added = concavity(points, (points - mean) @ axes.T, cell, surface, tol)
            out.append(Piece(points, added, (i, j)))
    return out


def _cell_bounds(cuts, i: int, j: int) -> np.ndarray:
    """(2, 2) [[lo0, hi0], [lo1, hi1]] of cell (i, j) in the principal frame (+-inf outside)."""
    b0 = np.concatenate([[-np.inf], cuts[0], [np.inf]])
    b1 = np.concatenate([[-np.inf], cuts[1], [np.inf]])
    return np.array([[b0[i], b0[i + 1]], [b1[j], b1[j + 1]]])


def _inside(s: np.ndarray, cell: np.ndarray, tol: float, axes=(0, 1)) -> np.ndarray:
    ok = np.ones(len(s), bool)
    for k in axes:
        ok &= (s[:, k] >= cell[k, 0] - tol) & (s[:, k] <= cell[k, 1] + tol)
    return ok


def _cell_points(s, f, edges, cuts, cell, tol) -> np.ndarray:
    """(p, 3) points of S in the cell (principal frame) that include every vertex of
    S ∩ C (module docstring: (i) vertices, (ii) edge-plane, (iii) triangle-line)."""
    parts = [s[_inside(s, cell, tol)]]
    for k in (0, 1):  # (ii) mesh edges through the cell's planes normal to axis k
        for plane in cell[k]:
            if not np.isfinite(plane):
                continue
            a, b = s[edges[:, 0]], s[edges[:, 1]]
            da, db = a[:, k] - plane, b[:, k] - plane
            cross = (da * db < 0) | (da == 0) | (db == 0)
            t = da[cross] / np.where(da[cross] == db[cross], 1.0, da[cross] - db[cross])
            p = a[cross] + (b[cross] - a[cross]) * t[:, None]
            p[:, k] = plane
            parts.append(p[_inside(p, cell, tol, axes=(1 - k,))])
    for c0 in cell[0]:  # (iii) triangles through the cell's edge lines
        for c1 in cell[1]:
            if np.isfinite(c0) and np.isfinite(c1):
                parts.append(_line_hits(s, f, c0, c1, tol))
    return np.concatenate(parts)


def _line_hits(s, f, c0: float, c1: float, tol: float) -> np.ndarray:
    """(h, 3) points where the line {s0 = c0, s1 = c1} meets the mesh's triangles (their
    projection on the first two axes holds (c0, c1), with a relative tolerance)."""
    a, b, c = s[f[:, 0]], s[f[:, 1]], s[f[:, 2]]
    e1, e2 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    r = np.array([c0, c1]) - a[:, :2]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    ok = np.abs(det) > 0
    slack = 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (r[:, 0] * e2[:, 1] - r[:, 1] * e2[:, 0]) / det
        w = (e1[:, 0] * r[:, 1] - e1[:, 1] * r[:, 0]) / det
        ok &= (u >= -slack) & (w >= -slack) & (u + w <= 1 + slack)
    z = a[ok, 2] + u[ok] * (b[ok, 2] - a[ok, 2]) + w[ok] * (c[ok, 2] - a[ok, 2])
    return np.stack([np.full(len(z), c0), np.full(len(z), c1), z], 1)


def _solid(pts: np.ndarray, tol: float) -> np.ndarray:
    """The points, with the corners of their bounding box grown by `tol` (at least 1e-6
    m) added where they are too few or too flat for a 3-D hull (`hull.check_solid`, or
    Qhull's own precision test): still a superset."""
    try:
        hull.check_solid(pts)
        ConvexHull(pts)
        return pts
    except (ValueError, QhullError):
        pad = max(tol, 1e-6)
        lo, hi = pts.min(0) - pad, pts.max(0) + pad
        box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])  # fmt: skip
        return np.concatenate([pts, box])


def _surface_tree(v: np.ndarray, f: np.ndarray) -> cKDTree:
    """A k-d tree of `SURFACE_SAMPLES` points on the triangles (by area) and the vertices."""
    rng = np.random.default_rng(0)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() > 0:
        pick = rng.choice(len(f), SURFACE_SAMPLES, p=area / area.sum())
        r1, r2 = rng.uniform(size=(2, SURFACE_SAMPLES))
        flip = r1 + r2 > 1
        r1, r2 = np.where(flip, 1 - r1, r1), np.where(flip, 1 - r2, r2)
        t = tri[pick]
        samples = t[:, 0] + r1[:, None] * (t[:, 1] - t[:, 0]) + r2[:, None] * (t[:, 2] - t[:, 0])
        v = np.concatenate([v, samples])
    return cKDTree(v)


def concavity(points: np.ndarray, local: np.ndarray, cell, surface: cKDTree, tol) -> float:
    """Largest distance, metres, from the outer boundary of conv(points) to the mesh
    surface (`surface`: samples of it): over the corners, edge midpoints and centres of
    the hull's triangles, leaving out those on the cell's cut planes (`local`: the same
    points in the principal frame), which lie inside the solid."""
    qhull = ConvexHull(points)
    tri, tri_local = points[qhull.simplices], local[qhull.simplices]
    mids = [(tri[:, i] + tri[:, j]) / 2 for i, j in ((0, 1), (1, 2), (2, 0))]
    mids_local = [(tri_local[:, i] + tri_local[:, j]) / 2 for i, j in ((0, 1), (1, 2), (2, 0))]
    probe = np.concatenate([points, tri.mean(1), *mids])
    probe_local = np.concatenate([local, tri_local.mean(1), *mids_local])
    on_cut = np.zeros(len(probe), bool)
    for k in (0, 1):
        for plane in cell[k]:
            if np.isfinite(plane):
                on_cut |= np.abs(probe_local[:, k] - plane) <= 1e3 * tol
    if on_cut.all():
        return 0.0
    return float(surface.query(probe[~on_cut])[0].max())
