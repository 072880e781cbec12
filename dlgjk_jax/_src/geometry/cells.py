"""Boxes in a mesh's principal frame, and the points of the mesh's solid in each.

A cell is a box {lo <= s <= hi} (bounds may be infinite) in the frame s of a mesh.
`cell_points` gives the points whose convex hull holds the cell's part of the mesh's
solid: the vertices of S ∩ C, where S is the mesh surface, and the cell's corners that
may lie in the solid (`decompose.py` states and proves the claim). `outside_by_rays`
tells which corners certainly do not: a ray from the corner along an axis that meets no
triangle reaches infinity without crossing the solid's boundary. It assumes nothing of
the mesh (closed or open, oriented or not, one shell or several), and where it cannot
certify a corner outside, the corner joins the piece.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

INF = float("inf")


class Cell(NamedTuple):
    """The box {lo <= s <= hi} in the principal frame s, metres (bounds may be infinite)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


WHOLE = Cell((-INF, -INF, -INF), (INF, INF, INF))
"""All of space: the one cell of the grid (1, 1)."""


def halves(cell: Cell, axis: int, at: float) -> tuple[Cell, Cell]:
    """The two cells of `cell` below and above the plane s[axis] = at."""
    hi, lo = list(cell.hi), list(cell.lo)
    hi[axis] = lo[axis] = at
    return Cell(cell.lo, tuple(hi)), Cell(tuple(lo), cell.hi)


def _inside(p: np.ndarray, cell: Cell, tol: float, axes=(0, 1, 2)) -> np.ndarray:
    ok = np.ones(len(p), bool)
    for k in axes:
        ok &= (p[:, k] >= cell.lo[k] - tol) & (p[:, k] <= cell.hi[k] + tol)
    return ok


def cell_points(s: np.ndarray, f: np.ndarray, cell: Cell, tol: float) -> np.ndarray:
    """(p, 3) points in the principal frame (`s`: the (n, 3) mesh vertices there) whose
    hull holds the cell's part of the solid (module docstring: (i) mesh vertices, (ii)
    edge-plane and (iii) triangle-line intersections, (iv) corners not certified outside
    by `outside_by_rays`). Only triangles whose bounding box meets the cell add to (i) to
    (iii): the others add none."""
    tri = s[f]
    near = np.all((tri.max(1) >= np.array(cell.lo) - tol)
                  & (tri.min(1) <= np.array(cell.hi) + tol), axis=1)  # fmt: skip
    g = f[near]
    used = np.unique(g)
    parts = [s[used[_inside(s[used], cell, tol)]]]
    edges = np.unique(np.sort(g[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), 1), axis=0)
    planes = [(k, b) for k in (0, 1, 2) for b in (cell.lo[k], cell.hi[k]) if np.isfinite(b)]
    for k, plane in planes:  # (ii) mesh edges through the cell's planes
        a, b = s[edges[:, 0]], s[edges[:, 1]]
        da, db = a[:, k] - plane, b[:, k] - plane
        cross = (da * db < 0) | (da == 0) | (db == 0)
        t = da[cross] / np.where(da[cross] == db[cross], 1.0, da[cross] - db[cross])
        p = a[cross] + (b[cross] - a[cross]) * t[:, None]
        p[:, k] = plane
        parts.append(p[_inside(p, cell, tol, axes=[j for j in (0, 1, 2) if j != k])])
    for (ka, pa), (kb, pb) in itertools.combinations(planes, 2):  # (iii) the edge lines
        if ka != kb:
            kc = 3 - ka - kb
            order = [ka, kb, kc]
            hits = _line_hits(s[:, order], g, pa, pb)[:, np.argsort(order)]
            parts.append(hits[_inside(hits, cell, tol, axes=(kc,))])
    corners = np.array(list(itertools.product(*zip(cell.lo, cell.hi, strict=True))))
    corners = corners[np.isfinite(corners).all(1)]
    if len(corners):  # (iv) the corners no ray certifies outside the solid
        parts.append(corners[~outside_by_rays(s, f, corners, tol)])
    return np.concatenate(parts)


def outside_by_rays(s: np.ndarray, f: np.ndarray, points: np.ndarray, tol: float) -> np.ndarray:
    """(p,) bool: some ray from the point along one of the six axis directions meets no
    triangle of the mesh (`s` (n, 3) vertices, `f` (f, 3) triangles), so the point lies
    outside every compact solid whose boundary is in the mesh (a path to infinity that
    crosses no boundary). Conservative: a triangle within `tol` of a ray, or seen edge-on
    along it, counts as met; False means "may be inside". No orientation is assumed."""
    out = np.zeros(len(points), bool)
    for c in (0, 1, 2):  # the rays along axis c: the triangles projected once for all
        a, b = [k for k in (0, 1, 2) if k != c]
        tri = s[f][:, :, [a, b, c]]
        det = _projected_det(tri)
        size = np.maximum(np.abs(tri[:, 1, :2] - tri[:, 0, :2]).max(1),
                          np.abs(tri[:, 2, :2] - tri[:, 0, :2]).max(1))  # fmt: skip
        thin = np.abs(det) <= 1e-9 * size**2  # seen edge-on: the ray may run along it
        lo, hi = tri[:, :, :2].min(1) - tol, tri[:, :, :2].max(1) + tol
        proper, proper_det = tri[~thin], det[~thin]
        for i in np.flatnonzero(~out):
            p = points[i]
            if np.all((lo[thin] <= p[[a, b]]) & (p[[a, b]] <= hi[thin]), axis=1).any():
                continue
            z = _crossings(proper, proper_det, p[a], p[b])[:, 2]
            out[i] = not (z >= p[c] - tol).any() or not (z <= p[c] + tol).any()
    return out


def _projected_det(tri: np.ndarray) -> np.ndarray:
    """(f,) twice the signed area of the (f, 3, 3) triangles projected on the first two
    axes."""
    e1, e2 = tri[:, 1, :2] - tri[:, 0, :2], tri[:, 2, :2] - tri[:, 0, :2]
    return e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]


def _line_hits(s, f, c0: float, c1: float) -> np.ndarray:
    """(h, 3) points where the line {s0 = c0, s1 = c1} meets the mesh's triangles (their
    projection on the first two axes holds (c0, c1), with a relative tolerance)."""
    tri = s[f]
    return _crossings(tri, _projected_det(tri), c0, c1)


def _crossings(tri: np.ndarray, det: np.ndarray, c0: float, c1: float) -> np.ndarray:
    """`_line_hits` of the (f, 3, 3) triangles `tri`, given their `_projected_det`."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    r = np.array([c0, c1]) - a[:, :2]
    ok = np.abs(det) > 0
    slack = 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (r[:, 0] * e2[:, 1] - r[:, 1] * e2[:, 0]) / det
        w = (e1[:, 0] * r[:, 1] - e1[:, 1] * r[:, 0]) / det
        ok &= (u >= -slack) & (w >= -slack) & (u + w <= 1 + slack)
    z = a[ok, 2] + u[ok] * (b[ok, 2] - a[ok, 2]) + w[ok] * (c[ok, 2] - a[ok, 2])
    return np.stack([np.full(len(z), c0), np.full(len(z), c1), z], 1)
