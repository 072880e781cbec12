"""Convex pieces whose union contains a mesh: a concave link as a few colliders.

One convex hull of a concave link (a gripper's fingers, a torso shell, a pedestal)
covers the empty space inside its concavities, so a "collision" verdict can come with
centimetres of true clearance. `decompose` cuts space into boxes (cells) and takes one
containing hull per cell, of the mesh surface in it and of the cell's corners that lie
inside the mesh.

The cells are the leaves of a k-d tree in the mesh's principal frame: each split cuts
one cell in two by a plane normal to one of the three axes. They tile space; a cell is
a box {lo <= s <= hi} whose bounds may be infinite.

Claim: for a compact solid A whose boundary lies in the mesh surface S (a closed mesh),
A ∩ C ⊆ conv((S ∩ C) ∪ (corners of C in A)) for every cell C; for an open mesh, S ∩ C
lies in conv(S ∩ C) trivially. So the pieces together contain the solid, and a body
wholly inside the link, touching no triangle, still meets a piece.

Proof. A compact set K lies in the convex hull of its boundary (each point of K lies on
a line whose intersection with K is compact; that intersection's extreme points are
boundary points of K). The boundary of K = A ∩ C lies in (∂A ∩ C) ∪ (A ∩ ∂C), and
∂A ∩ C ⊆ S ∩ C. A point x of A ∩ ∂C lies on a face F of C (a convex part of a plane):
A ∩ F is compact, so x is in the hull of its boundary relative to F, which lies in
(∂A ∩ F) ∪ (A ∩ ∂F); ∂F is a union of edges (parts of lines), and A ∩ E for an edge E
is compact, with its end points in ∂A ∩ E or at the ends of E, which are corners of C.
Every boundary point thus reduces to points of S ∩ C and corners of C in A.

S ∩ C is a union of convex polygons (triangles clipped by C); their vertices are (i)
mesh vertices in C, (ii) intersections of mesh edges with the cell's planes, (iii)
intersections of triangles with the cell's edge lines, and corners of C on a triangle.
`cells.cell_points` collects (i) to (iii) (with a tolerance that only adds points of S)
and (iv) every corner of C that no axis ray certifies outside (`cells.outside_by_rays`:
a ray from a point of A leaves A through ∂A ⊆ S, so a ray that meets no triangle starts
outside A). That holds the corners in A, and those on S, whatever the mesh's
orientation or closure. `hull.bounded_hull` of them contains the cell's part of the
claim. A flat or tiny piece is thickened by a box around its points.

Where to cut: from one cell (or a uniform grid of `GRIDS`, when asked), the piece that
adds most to the surface it covers (`concavity`: the largest distance from a piece's
boundary, away from its cut planes, to the mesh surface, measured on samples) is cut in
two where that helps most (`_Tree.refine`): across any of the three axes, at `SPLIT_AT`
of the extent of what its cell holds. This stops when every piece adds at most
`tolerance`, when the mesh has `MAX_PIECES`, or where no cut lowers what the piece adds
by a hundredth and by a quarter of the tolerance.

Checking pieces made elsewhere (a cache file): `covers` walks a `Decomposition`'s tree
(in its frame, which must be orthonormal), recomputes the points of every leaf, and
requires them inside that leaf's piece. That is the claim's premise, so pieces that
pass it contain the solid, whoever wrote them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from . import cells, hull
from .cells import WHOLE, Cell, cell_points

GRIDS = ((1, 1), (2, 1), (3, 1), (2, 2), (4, 1), (3, 2), (4, 2))
"""(cuts along the first principal axis, along the second): the uniform cell grids, in
the order tried (fewest pieces first)."""
START = ((1, 1),)
"""The grids `decompose` starts from by default: one cell, all cuts by `_Tree.refine`."""
MAX_PIECES = 16
"""Pieces per mesh at most, after `_Tree.refine`."""
SPLIT_AT = (1 / 3, 1 / 2, 2 / 3)
"""Where `_Tree.refine` tries a cut: fractions of the extent of what a cell holds."""
SURFACE_SAMPLES = 20_000
"""Points sampled on the mesh surface (by area, plus its vertices) to measure concavity."""
MAX_NODES = 512
"""Nodes a `Decomposition`'s tree may have (`covers` refuses more)."""


class Node(NamedTuple):
    """A node of the k-d tree: a split (axis 0, 1 or 2 at `at`, children `left` below and
    `right` above), or a leaf (axis -1)."""

    axis: int
    at: float = 0.0
    left: int = 0
    right: int = 0


LEAF = Node(-1)


class Piece(NamedTuple):
    """One convex piece of a decomposed mesh."""

    points: np.ndarray
    """(m, 3) vertices, metres, m <= max_vertices."""
    added_m: float
    """Largest distance from the piece's outer boundary to the mesh surface, metres
    (sampled; see the module docstring)."""
    leaf: int = 0
    """The tree node (a leaf) whose cell it covers."""


class Decomposition(NamedTuple):
    """A mesh's cells and their pieces: what `covers` needs to check them."""

    mean: np.ndarray
    """(3,) origin of the principal frame, metres."""
    axes: np.ndarray
    """(3, 3) rows: the frame's axes (orthonormal)."""
    tree: tuple[Node, ...]
    """The k-d tree, root first; its leaves are the cells."""
    pieces: list[Piece]
    """One per leaf that holds something of the solid."""


def decompose(vertices, faces, *, tolerance: float, max_vertices: int = hull.MAX_VERTICES,
              grids=START, refine: bool = True) -> list[Piece]:  # fmt: skip
    """Convex pieces whose union contains the mesh (module docstring).

    Args:
      vertices: (n, 3) mesh vertices, metres.
      faces: (f, 3) integer triangles into `vertices`.
      tolerance: metres; the first grid whose pieces add at most this is kept.
      max_vertices: vertex bound of each piece (`hull.containing_hull`).
      grids: the uniform grids to start from, the first whose pieces add at most
        `tolerance`, else the one that adds least (default: one cell).
      refine: cut the pieces that still add more than `tolerance` (`_Tree.refine`).

    Returns:
      The pieces (one for the grid (1, 1) unrefined: the single containing hull).
    """
    return decomposition(vertices, faces, tolerance=tolerance, max_vertices=max_vertices,
                         grids=grids, refine=refine).pieces  # fmt: skip


def decomposition(vertices, faces, *, tolerance: float, max_vertices: int = hull.MAX_VERTICES,
                  grids=START, refine: bool = True) -> Decomposition:  # fmt: skip
    """`decompose`, with the frame and the tree its pieces were cut by."""
    mesh = _Mesh(vertices, faces, max_vertices)
    best: tuple[float, _Tree | None] = (np.inf, None)
    for grid in grids:
        tree = _Tree(mesh)
        tree.grid(grid)
        worst = tree.worst()
        if best[1] is None or worst < best[0]:
            best = (worst, tree)
        if worst <= tolerance:
            break
    tree = best[1]
    assert tree is not None, "no grids"
    if refine:
        tree.refine(tolerance)
    pieces = [p._replace(leaf=n) for n, p in tree.pieces().items() if p is not None]
    return Decomposition(mesh.mean, mesh.axes, tuple(tree.nodes), pieces)


class _Mesh:
    """A mesh in its principal frame, with what building and measuring pieces needs."""

    def __init__(self, vertices, faces, max_vertices: int):
        self.v = hull.check_lengths(vertices, "mesh vertices").reshape(-1, 3)
        self.f = np.asarray(faces, np.int64).reshape(-1, 3)
        self.mean = self.v.mean(0)
        self.axes = np.linalg.svd(self.v - self.mean, full_matrices=False)[2]
        self.s, self.tol = _in_frame(self.v, self.mean, self.axes)
        self.max_vertices = max_vertices
        self.surface = _surface_tree(self.v, self.f)
        self._points: dict[Cell, np.ndarray] = {}
        self._pieces: dict[Cell, Piece | None] = {}

    def points(self, cell: Cell) -> np.ndarray:
        """(p, 3) `cell_points` of the cell, memoised."""
        if cell not in self._points:
            self._points[cell] = cell_points(self.s, self.f, cell, self.tol)
        return self._points[cell]

    def piece(self, cell: Cell) -> Piece | None:
        """The containing hull of the cell's points, with its concavity (None: the cell
        holds nothing of the solid), memoised."""
        if cell not in self._pieces:
            self._pieces[cell] = self._make_piece(cell)
        return self._pieces[cell]

    def _make_piece(self, cell: Cell) -> Piece | None:
        pts = self.points(cell)
        if len(pts) == 0:
            return None
        source = self.v if cell == WHOLE else _solid(pts, self.tol) @ self.axes + self.mean
        points = _hull(source, self.tol, self.max_vertices)
        local = (points - self.mean) @ self.axes.T
        return Piece(points, concavity(points, local, cell, self.surface, self.tol))


class _Tree:
    """A k-d tree being grown: its nodes, and each leaf's cell (its piece is the mesh's,
    `_Mesh.piece`)."""

    def __init__(self, mesh: _Mesh):
        self.mesh = mesh
        self.nodes: list[Node] = [LEAF]
        self.cells: dict[int, Cell] = {0: WHOLE}

    def pieces(self) -> dict[int, Piece | None]:
        return {leaf: self.mesh.piece(cell) for leaf, cell in self.cells.items()}

    def worst(self) -> float:
        return max(p.added_m for p in self.pieces().values() if p is not None)

    def split(self, leaf: int, axis: int, at: float) -> None:
        """Cut leaf `leaf` at s[axis] = at."""
        below, above = cells.halves(self.cells.pop(leaf), axis, at)
        n = len(self.nodes)
        self.nodes[leaf] = Node(axis, at, n, n + 1)
        self.nodes += [LEAF, LEAF]
        self.cells[n], self.cells[n + 1] = below, above

    def grid(self, grid) -> None:
        """The uniform grid's cells: cuts along the first two axes at equal steps."""
        lo, hi = self.mesh.s.min(0), self.mesh.s.max(0)
        for axis in (0, 1):
            for leaf in list(self.cells):
                for step in range(grid[axis] - 1, 0, -1):  # the last slab is cut each time
                    at = float(lo[axis] + (hi[axis] - lo[axis]) * step / grid[axis])
                    self.split(leaf, axis, at)
                    leaf = len(self.nodes) - 2  # the part below the cut

    def refine(self, tolerance: float) -> None:
        """Cut the pieces that add more than `tolerance` (module docstring)."""
        final: set[int] = set()
        while True:
            pieces = self.pieces()
            if sum(p is not None for p in pieces.values()) >= MAX_PIECES:
                return
            open_ = [(p.added_m, n) for n, p in pieces.items() if p is not None and n not in final]
            if not open_ or max(open_)[0] <= tolerance:
                return
            worst, leaf = max(open_)
            best = None
            for axis, at in self._cuts(leaf):
                kids = [self.mesh.piece(c) for c in cells.halves(self.cells[leaf], axis, at)]
                score = max((p.added_m for p in kids if p is not None), default=0.0)
                if best is None or score < best[0]:
                    best = (score, axis, at)
            if best is None or best[0] > worst - max(0.01 * worst, tolerance / 4):
                final.add(leaf)
                continue
            self.split(leaf, best[1], best[2])

    def _cuts(self, leaf: int) -> list[tuple[int, float]]:
        """(axis, at) of the cuts tried on a leaf: `SPLIT_AT` of its points' extent."""
        pts = self.mesh.points(self.cells[leaf])
        out = []
        for axis in (0, 1, 2):
            lo, hi = pts[:, axis].min(), pts[:, axis].max()
            out += [(axis, float(lo + (hi - lo) * t)) for t in SPLIT_AT if hi > lo]
        return out


def covers(vertices, faces, found: Decomposition) -> str | None:
    """Why the pieces of `found` may not contain the mesh's solid, or None when they do:
    the frame is orthonormal, the tree is a tree of at most `MAX_NODES` nodes whose
    cuts lie inside their cells, and every `cell_points` of every leaf (the claim's
    premise) lies in that leaf's piece, to 1e-9 of the mesh's extent.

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
    if not (np.all(v.min(0) <= mean) and np.all(mean <= v.max(0))):
        return "its frame's origin lies outside the mesh's bounding box"
    s, tol = _in_frame(v, mean, axes)
    if not (tol > 0 and np.allclose(s @ axes + mean, v, rtol=0, atol=tol)):
        return "its frame does not map the mesh back onto itself"
    leaves = _leaves(list(found.tree))
    if isinstance(leaves, str):
        return leaves
    named = [int(p.leaf) for p in found.pieces]
    if len(set(named)) != len(named) or not set(named) <= set(leaves):
        return "its pieces do not name distinct leaves of its tree"
    pieces = {int(p.leaf): np.asarray(p.points, np.float64) for p in found.pieces}
    for leaf, cell in leaves.items():
        pts = cell_points(s, f, cell, tol)
        if len(pts) == 0:
            continue
        if leaf not in pieces:
            return f"leaf {leaf} holds some of the solid but has no piece"
        why = _outside(v if cell == WHOLE else pts @ axes + mean, pieces[leaf], tol)
        if why:
            return f"leaf {leaf}: {why}"
    return None


def _in_frame(v: np.ndarray, mean: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, float]:
    """((n, 3) the mesh vertices `v` in the frame (`mean`, `axes` rows), the tolerance of
    its cell tests: 1e-9 of the mesh's largest extent there, metres). One rule for
    building pieces and for checking them."""
    s = (v - mean) @ axes.T
    return s, 1e-9 * float(np.max(s.max(0) - s.min(0)))


def _leaves(nodes: list) -> dict[int, Cell] | str:
    """{leaf: its cell} of a tree read from anywhere, or why it is not a k-d tree."""
    if not 1 <= len(nodes) <= MAX_NODES:
        return f"its tree has {len(nodes)} nodes, not 1 to {MAX_NODES}"
    out: dict[int, Cell] = {}
    seen, todo = set(), [(0, WHOLE)]
    while todo:
        n, cell = todo.pop()
        if n in seen or not 0 <= n < len(nodes):
            return f"its tree is not a tree (node {n})"
        seen.add(n)
        axis, at, left, right = nodes[n]
        if int(axis) == -1:
            out[n] = cell
            continue
        if int(axis) not in (0, 1, 2) or not cell.lo[int(axis)] < at < cell.hi[int(axis)]:
            return f"node {n} cuts outside its cell"
        below, above = cells.halves(cell, int(axis), float(at))
        todo += [(int(left), below), (int(right), above)]
    return out


def _outside(points: np.ndarray, piece: np.ndarray, tol: float) -> str | None:
    """Why the (p, 3) `points` are not all in conv(`piece`) to `tol`, or None."""
    try:
        hull.check_solid(piece)
        equations = ConvexHull(piece).equations  # normal . x + offset <= 0 inside
    except (ValueError, QhullError) as err:
        return f"its piece is not a solid ({str(err).splitlines()[0]})"
    out = (points @ equations[:, :3].T + equations[:, 3]).max()
    return None if out <= tol else f"a point of the surface lies {out:.3g} m outside its piece"


def _solid(pts: np.ndarray, tol: float) -> np.ndarray:
    """The points, with the corners of their bounding box grown by `tol` (at least 1e-6
    m) added where they are too few or too flat for a 3-D hull (`hull.check_solid`):
    still a superset."""
    try:
        hull.check_solid(pts)
        return pts
    except ValueError:
        return _padded(pts, tol)


def _padded(pts: np.ndarray, tol: float) -> np.ndarray:
    pad = max(tol, 1e-6)
    lo, hi = pts.min(0) - pad, pts.max(0) + pad
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                    for z in (lo[2], hi[2])])  # fmt: skip
    return np.concatenate([pts, box])


def _hull(pts: np.ndarray, tol: float, max_vertices: int) -> np.ndarray:
    """(m, 3) `hull.bounded_hull` of the points, padded (`_padded`) where Qhull finds
    them too flat for its precision."""
    try:
        return hull.bounded_hull(_solid(pts, tol), max_vertices=max_vertices)
    except (ValueError, QhullError):
        return hull.bounded_hull(_padded(pts, tol), max_vertices=max_vertices)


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
    bounds = tuple(zip(cell.lo, cell.hi, strict=True))
    qhull = ConvexHull(points)
    tri, tri_local = points[qhull.simplices], local[qhull.simplices]
    mids = [(tri[:, i] + tri[:, j]) / 2 for i, j in ((0, 1), (1, 2), (2, 0))]
    mids_local = [(tri_local[:, i] + tri_local[:, j]) / 2 for i, j in ((0, 1), (1, 2), (2, 0))]
    probe = np.concatenate([points, tri.mean(1), *mids])
    probe_local = np.concatenate([local, tri_local.mean(1), *mids_local])
    on_cut = np.zeros(len(probe), bool)
    for k in (0, 1, 2):
        for plane in bounds[k]:
            if np.isfinite(plane):
                on_cut |= np.abs(probe_local[:, k] - plane) <= 1e3 * tol
    if on_cut.all():
        return 0.0
    return float(surface.query(probe[~on_cut])[0].max())
