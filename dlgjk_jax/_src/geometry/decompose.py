"""Convex pieces whose union contains a mesh: a concave link as a few colliders.

One convex hull of a concave link (a gripper's fingers, a torso shell, a pedestal)
covers the empty space inside its concavities, so a "collision" verdict can come with
centimetres of true clearance. `decompose` cuts the mesh into cells and takes one
containing hull per cell.

The cells have no corners. Space is cut into slabs by planes normal to the mesh's first
principal axis; a slab is one cell, or is cut further by planes normal to the second or
the third axis (one of the two per slab) into prisms. Every cell C is an intersection
of half-spaces whose boundary planes come in two parallel families, so they meet, if at
all, in lines (never three in a point).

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
intersections of triangles with the cell's edge lines. `cell_points` collects exactly
these (with a tolerance that only adds points of S), and `hull.containing_hull` of them
contains conv(S ∩ C). A flat or tiny piece is thickened by a box around its points.

Where to cut: `decompose` tries the uniform `GRIDS` in order and keeps the first whose
pieces add at most `tolerance` to the surface they cover (`concavity`: the largest
distance from a piece's boundary, away from its cut planes, to the mesh surface,
measured on samples), else the one that adds least. While a piece still adds more than
`tolerance` and the mesh has fewer than `MAX_PIECES`, the piece that adds most is cut in
two where that helps most (`_refine`): a whole slab across any of the three axes, a
prism across its slab's second axis, at a third, a half or two thirds of the surface it
holds; a cut that does not lower what the piece adds by a tenth is not made.

Checking pieces made elsewhere (a cache file): `covers` requires the cells a
`Decomposition` names to tile space as above (in its frame, which must be orthonormal),
recomputes the points of S ∩ C for each, and requires them inside that cell's piece.
That is the claim's premise, so pieces that pass it contain the solid, whoever wrote
them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from . import hull

GRIDS = ((1, 1), (2, 1), (3, 1), (2, 2), (4, 1), (3, 2), (4, 2))
"""(cuts along the first principal axis, along the second): the uniform cell grids, in
the order tried (fewest pieces first)."""
MAX_PIECES = 16
"""Pieces per mesh at most, after `_refine`."""
SPLIT_AT = (1 / 3, 1 / 2, 2 / 3)
"""Where `_refine` tries a cut: fractions of the extent of the surface a cell holds."""
SURFACE_SAMPLES = 20_000
"""Points sampled on the mesh surface (by area, plus its vertices) to measure concavity."""
MAX_CELLS = 256
"""Cells a `Decomposition` may have (`covers` refuses more)."""


class Cell(NamedTuple):
    """{lo0 <= s0 <= hi0, lo1 <= s_k1 <= hi1} in the principal frame (s), metres; the
    bounds may be infinite. `lo1, hi1 = -inf, inf` is a whole slab."""

    lo0: float
    hi0: float
    k1: int
    """The slab's second axis: 1 or 2."""
    lo1: float
    hi1: float


WHOLE = Cell(-np.inf, np.inf, 1, -np.inf, np.inf)
"""The one cell of the grid (1, 1): all of space."""


class Piece(NamedTuple):
    """One convex piece of a decomposed mesh."""

    points: np.ndarray
    """(m, 3) vertices, metres, m <= max_vertices."""
    added_m: float
    """Largest distance from the piece's outer boundary to the mesh surface, metres
    (sampled; see the module docstring)."""
    cell: Cell = WHOLE
    """The cell whose surface it contains."""


class Decomposition(NamedTuple):
    """A mesh's cells and their pieces: what `covers` needs to check them."""

    mean: np.ndarray
    """(3,) origin of the principal frame, metres."""
    axes: np.ndarray
    """(3, 3) rows: the frame's axes (orthonormal)."""
    cells: tuple[Cell, ...]
    """Cells that tile space (module docstring), those without surface included."""
    pieces: list[Piece]
    """One per cell that holds some of the surface."""


def decompose(vertices, faces, *, tolerance: float, max_vertices: int = hull.MAX_VERTICES,
              grids=GRIDS, refine: bool = True) -> list[Piece]:  # fmt: skip
    """Convex pieces whose union contains the mesh (module docstring).

    Args:
      vertices: (n, 3) mesh vertices, metres.
      faces: (f, 3) integer triangles into `vertices`.
      tolerance: metres; the first grid whose pieces add at most this is kept.
      max_vertices: vertex bound of each piece (`hull.containing_hull`).
      grids: the uniform cell grids to try (`GRIDS`).
      refine: cut the pieces that still add more than `tolerance` (`_refine`).

    Returns:
      The pieces (one for the grid (1, 1) unrefined: the single containing hull).
    """
    return decomposition(vertices, faces, tolerance=tolerance, max_vertices=max_vertices,
                         grids=grids, refine=refine).pieces  # fmt: skip


def decomposition(vertices, faces, *, tolerance: float, max_vertices: int = hull.MAX_VERTICES,
                  grids=GRIDS, refine: bool = True) -> Decomposition:  # fmt: skip
    """`decompose`, with the frame and the cells its pieces were cut in."""
    mesh = _Mesh(vertices, faces, max_vertices)
    best: tuple[float, dict] = (np.inf, {})
    for grid in grids:
        pieces = {cell: mesh.piece(cell) for cell in mesh.grid_cells(grid)}
        worst = max(p.added_m for p in pieces.values() if p is not None)
        if not best[1] or worst < best[0]:
            best = (worst, pieces)
        if worst <= tolerance:
            break
    pieces = _refine(mesh, best[1], tolerance) if refine else best[1]
    kept = [p for p in pieces.values() if p is not None]
    return Decomposition(mesh.mean, mesh.axes, tuple(pieces), kept)


class _Mesh:
    """A mesh in its principal frame, with what building and measuring pieces needs."""

    def __init__(self, vertices, faces, max_vertices: int):
        self.v = hull.check_lengths(vertices, "mesh vertices").reshape(-1, 3)
        self.f = np.asarray(faces, np.int64).reshape(-1, 3)
        self.mean = self.v.mean(0)
        self.axes = np.linalg.svd(self.v - self.mean, full_matrices=False)[2]
        self.s = (self.v - self.mean) @ self.axes.T
        self.tol = 1e-9 * float(np.max(self.s.max(0) - self.s.min(0)))
        self.max_vertices = max_vertices
        self.surface = _surface_tree(self.v, self.f)
        self._points: dict[Cell, np.ndarray] = {}

    def grid_cells(self, grid) -> list[Cell]:
        """The cells of a uniform grid (cuts along the first two axes)."""
        lo, hi = self.s.min(0), self.s.max(0)
        bounds = [np.concatenate([[-np.inf], lo[k] + (hi[k] - lo[k]) * np.arange(1, grid[k])
                                  / grid[k], [np.inf]]) for k in (0, 1)]  # fmt: skip
        return [Cell(float(bounds[0][i]), float(bounds[0][i + 1]), 1, float(bounds[1][j]),
                     float(bounds[1][j + 1]))  # fmt: skip
                for i in range(grid[0]) for j in range(grid[1])]  # fmt: skip

    def points(self, cell: Cell) -> np.ndarray:
        """(p, 3) the points of S ∩ C in the principal frame (s), memoised."""
        if cell not in self._points:
            self._points[cell] = cell_points(self.s, self.f, cell, self.tol)
        return self._points[cell]

    def piece(self, cell: Cell) -> Piece | None:
        """The containing hull of the cell's surface, with its concavity (None: the cell
        holds none of the surface)."""
        pts = self.points(cell)
        if len(pts) == 0:
            return None
        source = self.v if cell == WHOLE else _solid(pts, self.tol) @ self.axes + self.mean
        points, _ = hull.containing_hull(_solid(source, self.tol), max_vertices=self.max_vertices)
        local = (points - self.mean) @ self.axes.T
        added = concavity(points, local, cell, self.surface, self.tol)
        return Piece(points, added, cell)


def _refine(mesh: _Mesh, pieces: dict, tolerance: float) -> dict:
    """`pieces` ({cell: piece or None}, tiling space) with the pieces that add more than
    `tolerance` cut where it helps most (module docstring), up to `MAX_PIECES`."""
    pieces, final = dict(pieces), set()
    while sum(p is not None for p in pieces.values()) < MAX_PIECES:
        open_ = [(p.added_m, c) for c, p in pieces.items() if p is not None and c not in final]
        if not open_ or max(open_)[0] <= tolerance:
            break
        worst, cell = max(open_)
        tried = [{kid: mesh.piece(kid) for kid in kids} for kids in _splits(mesh, cell)]
        scores = [max((p.added_m for p in t.values() if p is not None), default=0.0) for t in tried]
        if not tried or min(scores) > 0.9 * worst:
            final.add(cell)
            continue
        del pieces[cell]
        pieces.update(tried[int(np.argmin(scores))])
    return pieces


def _splits(mesh: _Mesh, cell: Cell) -> list[tuple[Cell, Cell]]:
    """The cuts `_refine` tries on `cell`: a whole slab across any axis, a prism across
    its slab's second axis, at `SPLIT_AT` of the extent of its surface."""
    pts = mesh.points(cell)
    slab = np.isinf(cell.lo1) and np.isinf(cell.hi1)
    out = []
    for axis in (0, 1, 2) if slab else (cell.k1,):
        lo, hi = pts[:, axis].min(), pts[:, axis].max()
        for at in lo + (hi - lo) * np.array(SPLIT_AT):
            c = float(at)
            if axis == 0:
                out.append((cell._replace(hi0=c), cell._replace(lo0=c)))
            else:
                out.append((cell._replace(k1=axis, hi1=c), cell._replace(k1=axis, lo1=c)))
    return out


def covers(vertices, faces, found: Decomposition) -> str | None:
    """Why the pieces of `found` may not contain the mesh's solid, or None when they do:
    the frame is orthonormal, the cells tile space as the module docstring says (at
    most `MAX_CELLS`), and every point of S ∩ C of every cell (`cell_points`: the
    claim's premise) lies in that cell's piece, to 1e-9 of the mesh's extent.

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
    cells = [Cell(float(c[0]), float(c[1]), int(c[2]), float(c[3]), float(c[4]))
             for c in found.cells]  # fmt: skip
    why = _tiling(cells)
    if why:
        return why
    pieces = {p.cell: np.asarray(p.points, np.float64) for p in found.pieces}
    s = (v - mean) @ axes.T
    tol = 1e-9 * float(np.max(s.max(0) - s.min(0)))
    for cell in cells:
        pts = cell_points(s, f, cell, tol)
        if len(pts) == 0:
            continue
        if cell not in pieces:
            return f"cell {tuple(cell)} holds some of the surface but has no piece"
        why = _outside(v if cell == WHOLE else pts @ axes + mean, pieces[cell], tol)
        if why:
            return f"cell {tuple(cell)}: {why}"
    return None


def _tiling(cells: list[Cell]) -> str | None:
    """Why `cells` do not tile space (slabs along the first axis, each whole or cut
    along one of the other two), or None."""
    if not 1 <= len(cells) <= MAX_CELLS:
        return f"it has {len(cells)} cells, not 1 to {MAX_CELLS}"
    slabs: dict[tuple[float, float], list[Cell]] = {}
    for cell in cells:
        slabs.setdefault((cell.lo0, cell.hi0), []).append(cell)
    if not _chain(sorted(slabs)):
        return "its slabs do not tile the first axis"
    for bounds, inside in slabs.items():
        if len({c.k1 for c in inside}) != 1 or inside[0].k1 not in (1, 2):
            return f"slab {bounds} is cut along more than one axis, or not the second or third"
        if not _chain(sorted((c.lo1, c.hi1) for c in inside)):
            return f"the cells of slab {bounds} do not tile it"
    return None


def _chain(intervals: list[tuple[float, float]]) -> bool:
    """Whether the sorted `intervals` run from -inf to inf, each ending where the next
    begins, none empty."""
    if not intervals or intervals[0][0] != -np.inf or intervals[-1][1] != np.inf:
        return False
    ends_meet = all(a[1] == b[0] for a, b in zip(intervals, intervals[1:], strict=False))
    return ends_meet and all(lo < hi for lo, hi in intervals)


def _outside(points: np.ndarray, piece: np.ndarray, tol: float) -> str | None:
    """Why the (p, 3) `points` are not all in conv(`piece`) to `tol`, or None."""
    try:
        hull.check_solid(piece)
        equations = ConvexHull(piece).equations  # normal . x + offset <= 0 inside
    except (ValueError, QhullError) as err:
        return f"its piece is not a solid ({str(err).splitlines()[0]})"
    out = (points @ equations[:, :3].T + equations[:, 3]).max()
    return None if out <= tol else f"a point of the surface lies {out:.3g} m outside its piece"


def _order(cell: Cell) -> list[int]:
    """The principal-frame columns as (first axis, the slab's second axis, the third)."""
    return [0, cell.k1, 3 - cell.k1]


def _inside(s: np.ndarray, bounds: np.ndarray, tol: float, axes=(0, 1)) -> np.ndarray:
    ok = np.ones(len(s), bool)
    for k in axes:
        ok &= (s[:, k] >= bounds[k, 0] - tol) & (s[:, k] <= bounds[k, 1] + tol)
    return ok


def cell_points(s: np.ndarray, f: np.ndarray, cell: Cell, tol: float) -> np.ndarray:
    """(p, 3) points of S in the cell, in the principal frame (`s`: the (n, 3) mesh
    vertices there), that include every vertex of S ∩ C (module docstring: (i) mesh
    vertices, (ii) edge-plane, (iii) triangle-line intersections). Only triangles whose
    bounding box meets the cell are read: the others add none."""
    order = _order(cell)
    sp = s[:, order]  # the cell's axes first
    bounds = np.array([[cell.lo0, cell.hi0], [cell.lo1, cell.hi1]])
    tri = sp[f]
    near = np.all((tri[:, :, :2].max(1) >= bounds[:, 0] - tol)
                  & (tri[:, :, :2].min(1) <= bounds[:, 1] + tol), axis=1)  # fmt: skip
    f = f[near]
    used = np.unique(f)
    parts = [sp[used[_inside(sp[used], bounds, tol)]]]
    edges = np.unique(np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), 1), axis=0)
    for k in (0, 1):  # (ii) mesh edges through the cell's planes normal to axis k
        for plane in bounds[k]:
            if not np.isfinite(plane):
                continue
            a, b = sp[edges[:, 0]], sp[edges[:, 1]]
            da, db = a[:, k] - plane, b[:, k] - plane
            cross = (da * db < 0) | (da == 0) | (db == 0)
            t = da[cross] / np.where(da[cross] == db[cross], 1.0, da[cross] - db[cross])
            p = a[cross] + (b[cross] - a[cross]) * t[:, None]
            p[:, k] = plane
            parts.append(p[_inside(p, bounds, tol, axes=(1 - k,))])
    for c0 in bounds[0]:  # (iii) triangles through the cell's edge lines
        for c1 in bounds[1]:
            if np.isfinite(c0) and np.isfinite(c1):
                parts.append(_line_hits(sp, f, c0, c1, tol))
    return np.concatenate(parts)[:, order]  # the order is its own inverse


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


def concavity(points: np.ndarray, local: np.ndarray, cell: Cell, surface: cKDTree,
              tol) -> float:  # fmt: skip
    """Largest distance, metres, from the outer boundary of conv(points) to the mesh
    surface (`surface`: samples of it): over the corners, edge midpoints and centres of
    the hull's triangles, leaving out those on the cell's cut planes (`local`: the same
    points in the principal frame), which lie inside the solid."""
    local = local[:, _order(cell)]
    bounds = ((cell.lo0, cell.hi0), (cell.lo1, cell.hi1))
    qhull = ConvexHull(points)
    tri, tri_local = points[qhull.simplices], local[qhull.simplices]
    mids = [(tri[:, i] + tri[:, j]) / 2 for i, j in ((0, 1), (1, 2), (2, 0))]
    mids_local = [(tri_local[:, i] + tri_local[:, j]) / 2 for i, j in ((0, 1), (1, 2), (2, 0))]
    probe = np.concatenate([points, tri.mean(1), *mids])
    probe_local = np.concatenate([local, tri_local.mean(1), *mids_local])
    on_cut = np.zeros(len(probe), bool)
    for k in (0, 1):
        for plane in bounds[k]:
            if np.isfinite(plane):
                on_cut |= np.abs(probe_local[:, k] - plane) <= 1e3 * tol
    if on_cut.all():
        return 0.0
    return float(surface.query(probe[~on_cut])[0].max())
