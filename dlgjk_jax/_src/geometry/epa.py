"""Penetration depth of two overlapping convex shapes: a fixed-size, branch-free EPA.

The penetration depth of convex A and B is the length of the shortest translation that
separates them: the distance from the origin to the boundary of C = A - B when the
origin is inside C. The Expanding Polytope Algorithm (van den Bergen, "Proximity
Queries and Penetration Depth Computation on 3D Game Objects", GDC 2001; "Collision
Detection in Interactive 3D Environments", Morgan Kaufmann 2003, section 4.3.3) finds
it: a polytope P of support points of C that holds the origin is grown, one support
point per iteration, in the outward normal of its face nearest the origin, until that
face's plane supports C.

Bounds. Every vertex of P is a point of C, so P is inside C, and while the origin is
inside P the distance d_P from the origin to P's boundary (its nearest face plane) is a
lower bound on the depth. For any unit direction n, the support value h_C(n) = max over
C of <n, c> is an upper bound (the origin moved by h_C(n) n leaves C behind). An
iteration queries h_C at the nearest face's normal, so each gives a bracket
[d_P, h_C(n)]; `converged` is set when it is within `tolerance` plus
`gjk_distance.RELATIVE_GAP_EPS` eps d_P, as GJK's duality gap.

Seed. GJK (`gjk_distance.py`) stops on overlap with a simplex whose nearest point is
within its tolerance of the origin, and EPA must start from a polytope that holds the
origin inside, not on its boundary (a face through the origin is rebuilt through it at
every step: EPA would stall at depth 0). So, by the simplex GJK ends with:
- a tetrahedron holds the origin: it is the seed;
- a triangle holds the origin's projection inside it: the seed is the bipyramid of the
  triangle and C's support points on both sides of its plane (the triangle is a
  section of it, not a face; MuJoCo's EPA does the same);
- a segment through the origin: a spindle, the segment and a ring of C's support
  points in three directions normal to it, 120 degrees apart (the segment is its
  axis);
- a point: it is a support point of C, so the depth is within GJK's tolerance, unless
  GJK's first direction was 0 (the shapes' vertex means coincide, as for identical
  shapes); the seed is then the spindle along a segment of C's support points in two
  opposite directions (`_AXIS`, off the coordinate axes so that boxes do not tie).
A C with no volume (a flat or thinner shape) gives depth 0. Where the origin is outside
the seed after all, the nearest face has a negative distance and the steps grow the
polytope towards it.

Polytope, branch-free. P is stored in fixed arrays (`_size(iterations)` vertices and
faces), each face three vertex indices wound outward (the seed's winding is fixed by
the sign of its volume) with the faces across its three edges. An iteration adds the
support point w, removes the faces that see it (those joined to the nearest face:
rounding may call a far face seeing, and only a connected region keeps the polytope a
sphere), and joins w to the horizon (the edges between seen and unseen faces, at most
`HORIZON`) by new faces, placed in free slots by ranks (cumulative sums), with their
neighbours found by scatters over vertex indices: O(faces) work, no search over edge
pairs. The horizon must be one simple cycle with h = r + 2 edges for r removed
faces (Euler's formula for a disc); a step that breaks that (rounding on nearly
coplanar faces) or that would overflow the arrays is not taken: the query stops with
the polytope it had, whose bounds still hold, and `converged` False.

Gradients. The nearest face's vertex indices and the barycentric weights of the
origin's projection on it are taken under `stop_gradient`; the witness points are
recomputed from the input coordinates with them, and the depth is the length of their
difference, so `jax.grad` gives the envelope gradient (lambda_i n on the face's
support points: the derivative of a plane's distance from the origin) wherever the
nearest face is unique, and is finite everywhere.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import gjk_distance as gjk_lib
from . import support as shapes
from .support import Shape

DEFAULT_ITERATIONS = 32
"""Upper bound on EPA iterations (support points added to the seed)."""
HORIZON = 32
"""Most horizon edges one step may join to its new point (a step with more is refused)."""

_TETRA = ((0, 1, 2), (0, 3, 1), (1, 3, 2), (0, 2, 3))
_BIPYRAMID = ((0, 1, 3), (1, 2, 3), (2, 0, 3), (1, 0, 4), (2, 1, 4), (0, 2, 4))
"""A triangle 0 1 2 and apexes 3, 4 on either side of it."""
_SPINDLE = ((0, 2, 3), (0, 3, 4), (0, 4, 2), (1, 3, 2), (1, 4, 3), (1, 2, 4))
"""A segment 0 1 and a ring 2 3 4 around it."""
_AXIS = tuple(np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0))
"""The spindle's axis where GJK's simplex is a point: a direction off the axes."""
_RING_ANGLES = tuple(0.3 + 2 * np.pi * np.arange(3) / 3)
"""The spindle's ring directions (radians about its axis)."""


def _adjacency(faces) -> np.ndarray:
    """(F, 3) the face across each edge (v_k, v_k+1) of each of a closed, consistently
    wound triangulation's faces."""
    edge_face = {}
    for f, face in enumerate(faces):
        for k in range(3):
            edge_face[face[k], face[(k + 1) % 3]] = f
    return np.array(
        [[edge_face[face[(k + 1) % 3], face[k]] for k in range(3)] for face in faces], np.int32
    )


class EPAResult(NamedTuple):
    """Result of one penetration query (add leading axes when vmapped)."""

    depth: jax.Array
    """() penetration depth, metres, >= 0: the distance from the origin to the nearest
    face of the final polytope (0 when the shapes do not overlap)."""
    depth_upper_bound: jax.Array
    """() metres: the least support value h_C(n) found, >= the true depth."""
    normal: jax.Array
    """(3,) unit direction from A into B: moving B by +depth * normal, or A by -depth *
    normal, separates them (coal's `DistanceResult.normal` convention)."""
    point_a: jax.Array
    """(3,) witness point on A: its deepest point into B, along the normal."""
    point_b: jax.Array
    """(3,) witness point on B; point_a - point_b = depth * normal."""
    converged: jax.Array
    """() bool: the bracket closed within the tolerance."""
    iterations: jax.Array
    """() int32 support points added."""
    ia: jax.Array
    """(3,) int32 the nearest face's vertex indices into A."""
    ib: jax.Array
    """(3,) int32 the nearest face's vertex indices into B."""
    lam: jax.Array
    """(3,) barycentric weights of the origin's projection on that face (not
    differentiable): point_a = lam @ A[ia], point_b = lam @ B[ib]."""


class State(NamedTuple):
    """Loop state of one EPA query; V = F = `_size(iterations)`."""

    i: jax.Array  # () int32 iterations done
    verts: jax.Array  # (V, 3) polytope vertices (points of C)
    ia: jax.Array  # (V,) int32 vertex indices into A
    ib: jax.Array  # (V,) int32 vertex indices into B
    nv: jax.Array  # () int32 vertices used
    faces: jax.Array  # (F, 3) int32 vertex indices, wound outward
    adj: jax.Array  # (F, 3) int32 the face across each edge
    valid: jax.Array  # (F,) bool
    upper: jax.Array  # () least support value found
    converged: jax.Array  # () bool
    done: jax.Array  # () bool


def _size(iterations: int) -> int:
    """Slots for vertices and faces: the bipyramid's 5 vertices and 6 faces, plus one
    vertex and (net) two faces per iteration; the removal step needs r + 2 free slots
    before it frees r, so faces get 2 more than the net count."""
    return 6 + 2 * iterations + 2


def face_planes(verts, faces, valid):
    """((F, 3) unit outward normals, (F,) plane distances from the origin, (F,) bool
    usable: valid and not degenerate)."""
    v0, v1, v2 = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    n = jnp.cross(v1 - v0, v2 - v0)
    nn = jnp.sum(n * n, -1)
    scale = jnp.maximum(jnp.sum((v1 - v0) ** 2, -1), jnp.sum((v2 - v0) ** 2, -1))
    eps = jnp.finfo(verts.dtype).eps
    usable = valid & (nn > (64 * eps) ** 2 * scale * scale) & (scale > 0)
    unit = n / jnp.sqrt(jnp.where(usable, nn, 1.0))[:, None]
    dist = jnp.sum(unit * v0, -1)
    return unit, dist, usable


def _nearest(unit, dist, usable):
    """(index, unit normal, distance, whether any) of the usable face nearest the
    origin, from `face_planes`."""
    f = jnp.argmin(jnp.where(usable, dist, jnp.inf)).astype(jnp.int32)
    return f, unit[f], dist[f], jnp.any(usable)


def _ring(a: Shape, b: Shape, p, q):
    """(3,) indices into A, into B and (3, 3) points of C: its support points in three
    directions normal to the line p-q, 120 degrees apart (turned off the axes, so that
    they do not tie on an axis-aligned box's faces)."""
    line = q - p
    eye = jnp.eye(3, dtype=p.dtype)
    tiny = jnp.finfo(p.dtype).tiny
    u = jnp.cross(line, eye[jnp.argmin(jnp.abs(line))])
    u = u / jnp.sqrt(jnp.maximum(jnp.dot(u, u), tiny))
    v = jnp.cross(line, u) / jnp.sqrt(jnp.maximum(jnp.dot(line, line), tiny))
    found = [shapes.difference_support(a, b, np.cos(t) * u + np.sin(t) * v) for t in _RING_ANGLES]
    return tuple(jnp.stack(x) for x in zip(*found, strict=True))


def _five(a: Shape, b: Shape, st: gjk_lib.State):
    """(5,) indices into A, into B, (5, 3) points, and whether they are a bipyramid over
    GJK's triangle (else a spindle around a segment through C): the 5-vertex seeds."""
    k = jnp.sum(st.mask)
    tri = st.simplex[:3]
    n = jnp.cross(tri[1] - tri[0], tri[2] - tri[0])
    ja_up, jb_up, up = shapes.difference_support(a, b, n)
    ja_dn, jb_dn, dn = shapes.difference_support(a, b, -n)
    over = (jnp.concatenate([st.ia[:3], jnp.stack([ja_up, ja_dn])]),
            jnp.concatenate([st.ib[:3], jnp.stack([jb_up, jb_dn])]),
            jnp.concatenate([tri, up[None], dn[None]]))  # fmt: skip
    d = jnp.asarray(_AXIS, st.simplex.dtype)
    ja_lo, jb_lo, lo = shapes.difference_support(a, b, -d)
    ja_hi, jb_hi, hi = shapes.difference_support(a, b, d)
    two = k == 2  # GJK's segment holds the origin; else one through C along _AXIS
    ends_a = jnp.where(two, st.ia[:2], jnp.stack([ja_lo, ja_hi]))
    ends_b = jnp.where(two, st.ib[:2], jnp.stack([jb_lo, jb_hi]))
    ends = jnp.where(two, st.simplex[:2], jnp.stack([lo, hi]))
    ra, rb, ring = _ring(a, b, ends[0], ends[1])
    spindle = (jnp.concatenate([ends_a, ra]), jnp.concatenate([ends_b, rb]),
               jnp.concatenate([ends, ring]))  # fmt: skip
    bipyramid = k == 3
    picked = tuple(jnp.where(bipyramid, x, y) for x, y in zip(over, spindle, strict=True))
    return (*picked, bipyramid)


def seed(a: Shape, b: Shape, st: gjk_lib.State, iterations: int) -> State:
    """The first polytope (module docstring) from GJK's final state, on the shapes in
    GJK's frame (`gjk_distance.constants`)."""
    size = _size(iterations)
    ia5, ib5, pts5, bipyramid = _five(a, b, st)
    tetra = st.mask[3]
    five = jnp.where(tetra, jnp.concatenate([st.simplex, st.simplex[:1]]), pts5)
    ia5 = jnp.where(tetra, jnp.append(st.ia, st.ia[0]), ia5)
    ib5 = jnp.where(tetra, jnp.append(st.ib, st.ib[0]), ib5)

    def pick(table):  # the seed's (size, 3) rows: tetrahedron, bipyramid or spindle
        five_vertex = jnp.where(bipyramid, table(_BIPYRAMID), table(_SPINDLE))
        return jnp.where(tetra, table(_TETRA), five_vertex)

    faces = pick(lambda f: _padded(f, size))
    adj = pick(lambda f: _padded(_adjacency(f), size))
    valid = jnp.arange(size) < jnp.where(tetra, len(_TETRA), 6)
    nv = jnp.where(tetra, 4, 5).astype(jnp.int32)
    verts = jnp.zeros((size, 3), five.dtype).at[:5].set(five)
    # one winding for all faces: outward when the signed volume about the centroid is > 0
    centroid = jnp.sum(jnp.where((jnp.arange(5) < nv)[:, None], five, 0), 0) / nv
    v = verts[faces] - centroid[None, None]
    volume = jnp.einsum("fi,fi->f", v[:, 0], jnp.cross(v[:, 1], v[:, 2]))
    flip = jnp.sum(jnp.where(valid, volume, 0)) < 0
    faces = jnp.where(flip, faces[:, jnp.array([0, 2, 1])], faces)
    adj = jnp.where(flip, adj[:, jnp.array([2, 1, 0])], adj)
    pad = jnp.zeros(size - 5, jnp.int32)
    return State(
        i=jnp.int32(0),
        verts=verts,
        ia=jnp.concatenate([ia5.astype(jnp.int32), pad]),
        ib=jnp.concatenate([ib5.astype(jnp.int32), pad]),
        nv=nv,
        faces=faces,
        adj=adj,
        valid=valid,
        upper=jnp.asarray(jnp.inf, five.dtype),
        converged=jnp.bool_(False),
        done=~st.overlap,  # GJK did not find the origin inside: nothing to grow
    )


def _padded(table, size: int) -> jax.Array:
    """(size, 3) int32: the rows of `table`, then zeros."""
    out = np.zeros((size, 3), np.int32)
    out[: len(table)] = np.asarray(table)
    return jnp.asarray(out)


def _horizon(st: State, visible):
    """The horizon edges (an edge of a seen face whose neighbour is unseen), compacted:
    ((HORIZON,) edge indices (face-major, 3 per face; the first h live), (HORIZON,) bool
    live, h). Edges past HORIZON are dropped (`_grown` then refuses the step)."""
    size = st.faces.shape[0]
    horizon = jnp.repeat(visible, 3) & ~visible[st.adj.reshape(-1)]
    rank = jnp.cumsum(horizon) - 1
    keep = jnp.where(horizon & (rank < HORIZON), rank, HORIZON)
    edges = (
        jnp.zeros(HORIZON, jnp.int32)
        .at[keep]
        .set(jnp.arange(3 * size, dtype=jnp.int32), mode="drop")
    )
    h = jnp.sum(horizon)
    return edges, jnp.arange(HORIZON) < h, h


def _grown(st: State, w, ja, jb, visible) -> tuple[State, jax.Array]:
    """(the polytope with w joined to the horizon of the `visible` faces, whether that
    step is consistent: one simple horizon cycle, r + 2 edges, room in the arrays)."""
    size = st.faces.shape[0]
    edges, live, h = _horizon(st, visible)
    face, k = edges // 3, edges % 3
    start, end = st.faces[face, k], st.faces[face, (k + 1) % 3]
    out, rank = jnp.int32(size), jnp.arange(HORIZON, dtype=jnp.int32)
    starts = jnp.zeros(size, jnp.int32).at[jnp.where(live, start, out)].add(1, mode="drop")
    ends = jnp.zeros(size, jnp.int32).at[jnp.where(live, end, out)].add(1, mode="drop")
    simple = jnp.all(~live | ((starts[start] == 1) & (starts[end] == 1) & (ends[end] == 1)))
    free = ~(st.valid & ~visible)
    room = (h <= HORIZON) & (h <= jnp.sum(free)) & (st.nv < size)
    ok = simple & (h == jnp.sum(visible) + 2) & room
    # slots: the r-th horizon edge's face goes to the r-th free slot
    free_rank = jnp.cumsum(free) - 1
    to = jnp.where(free & (free_rank < HORIZON), free_rank, HORIZON)
    slot = jnp.zeros(HORIZON, jnp.int32).at[to].set(jnp.arange(size, dtype=jnp.int32), mode="drop")
    start_of = jnp.zeros(size, jnp.int32).at[jnp.where(live, start, out)].set(rank, mode="drop")
    end_of = jnp.zeros(size, jnp.int32).at[jnp.where(live, end, out)].set(rank, mode="drop")
    across = st.adj[face, k]  # the unseen face g across each horizon edge
    # g's edge back to the seen face now borders the new face
    back = jnp.argmax(st.adj[across] == face[:, None], -1).astype(jnp.int32)
    adj = st.adj.at[jnp.where(live, across, out), back].set(slot, mode="drop")
    new = jnp.where(live, slot, out)
    nv = st.nv
    faces = st.faces.at[new].set(jnp.stack([start, end, jnp.full_like(start, nv)], -1), mode="drop")
    neighbours = jnp.stack([across, slot[start_of[end]], slot[end_of[start]]], -1)
    adj = adj.at[new].set(neighbours, mode="drop")
    valid = (st.valid & ~visible).at[new].set(True, mode="drop")
    grown = st._replace(
        verts=st.verts.at[nv].set(w, mode="drop"),
        ia=st.ia.at[nv].set(ja, mode="drop"),
        ib=st.ib.at[nv].set(jb, mode="drop"),
        nv=nv + 1,
        faces=faces,
        adj=adj,
        valid=valid,
    )
    return grown, ok


def _visible_region(st: State, seen, f):
    """(F,) bool: the faces that see w and are joined to the nearest face f through
    faces that see it (in exact arithmetic all of them: the region a point outside a
    convex polytope sees is a disc), and faces all of whose neighbours are in it (a face
    rounding called unseen inside the disc). Faces cut off by rounding stay, so the
    region stays a disc."""
    region = jnp.arange(seen.shape[0]) == f

    def grow(r):
        return r | (seen & jnp.any(r[st.adj], -1))

    def cond(c):
        return jnp.any(c[1] != c[0])

    _, region = jax.lax.while_loop(cond, lambda c: (c[1], grow(c[1])), (region, grow(region)))
    return region | (st.valid & jnp.all(region[st.adj], -1))


def step(a: Shape, b: Shape, st: State, tol) -> State:
    """One EPA iteration (module docstring) on the shapes in GJK's frame."""
    unit, dist, usable = face_planes(st.verts, st.faces, st.valid)
    f, n, d, any_face = _nearest(unit, dist, usable)
    ja, jb, w = shapes.difference_support(a, b, n)
    hw = jnp.dot(n, w)
    upper = jnp.minimum(st.upper, jnp.where(any_face, hw, jnp.inf))
    rel = gjk_lib.RELATIVE_GAP_EPS * jnp.finfo(w.dtype).eps
    converged = any_face & (hw - d <= tol + rel * jnp.abs(d))
    used = jnp.arange(st.verts.shape[0]) < st.nv
    repeated = jnp.any(used & (st.ia == ja) & (st.ib == jb))
    seen = st.valid & (jnp.sum(unit * w[None], -1) - dist > tol)
    grown, ok = _grown(st, w, ja, jb, _visible_region(st, seen, f))
    stop = converged | repeated | ~any_face | ~ok
    kept = jax.tree.map(lambda old, new: jnp.where(stop, old, new), st, grown)
    return kept._replace(i=st.i + 1, upper=upper, converged=converged, done=stop)


def iterate(a: Shape, b: Shape, st: State, tol, iterations: int) -> State:
    """EPA iterations until converged, stopped or `iterations` done."""

    def cond(s):
        return (s.i < iterations) & ~s.done

    return jax.lax.while_loop(cond, lambda s: step(a, b, s, tol), st)


def finish(points_a: Shape, points_b: Shape, st: State) -> EPAResult:
    """Result from the final polytope, differentiable in the shapes: the witness points
    recomputed from the input coordinates with the nearest face's indices and weights
    fixed, in GJK's frame (`gjk_distance.centre`) and moved back."""
    f, n, d, any_face = _nearest(*face_planes(st.verts, st.faces, st.valid))
    tri = st.verts[st.faces[f]]
    p = d * n
    area = jnp.dot(n, jnp.cross(tri[1] - tri[0], tri[2] - tri[0]))
    lam = jnp.stack([
        jnp.dot(n, jnp.cross(tri[1] - p, tri[2] - p)),
        jnp.dot(n, jnp.cross(tri[2] - p, tri[0] - p)),
        jnp.dot(n, jnp.cross(tri[0] - p, tri[1] - p)),
    ]) / jnp.where(area > 0, area, 1.0)  # fmt: skip
    lam = jax.lax.stop_gradient(jnp.where(area > 0, lam, 1.0 / 3.0))
    c = gjk_lib.centre(points_a, points_b)
    near_a = lam @ (shapes.vertices(points_a, st.ia[st.faces[f]]) - c[None])
    near_b = lam @ (shapes.vertices(points_b, st.ib[st.faces[f]]) - c[None])
    gap = near_a - near_b
    gg = jnp.dot(gap, gap)
    inside = any_face & (d > 0) & (gg > 0)
    depth = jnp.where(inside, jnp.sqrt(jnp.where(inside, gg, 1.0)), 0.0)
    finite = shapes.finite(points_a) & shapes.finite(points_b)
    upper = jnp.maximum(st.upper, 0.0)
    return EPAResult(
        depth=jnp.where(finite, depth, jnp.nan),
        depth_upper_bound=jnp.where(finite, jax.lax.stop_gradient(upper), jnp.nan),
        normal=jax.lax.stop_gradient(jnp.where(any_face, n, 0.0)),
        point_a=near_a + c,
        point_b=near_b + c,
        converged=st.converged & finite,
        iterations=st.i,
        ia=st.ia[st.faces[f]],
        ib=st.ib[st.faces[f]],
        lam=lam,
    )
