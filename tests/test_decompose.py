"""Decomposed meshes keep "free" true: the union of the pieces contains the solid, not
only its surface. Judged by closed forms of the solids (a U-shaped block, an open box
shell), by coal's distances in float64, and on a robot by Pinocchio + coal on the
original meshes."""

import numpy as np
import pytest

coal = pytest.importorskip("coal", reason="coal is in the 'test' extra")
trimesh = pytest.importorskip("trimesh")

import dlgjk_jax  # noqa: E402
from dlgjk_jax._src.geometry import cells, decompose, hull  # noqa: E402
from dlgjk_jax.judges import coal_distance, coal_hull  # noqa: E402

from .helpers import covered, in_u, u_block  # noqa: E402


@pytest.mark.parametrize("grid", decompose.GRIDS)
def test_every_grid_contains_the_whole_solid(grid):
    """Points of the U block's solid (by its closed form), its surface and its corners
    lie in the union of the pieces, for every grid."""
    solid = u_block()
    pieces = decompose.decompose(solid.vertices, solid.faces, tolerance=0.0, grids=(grid,))
    rng = np.random.default_rng(sum(grid))
    p = rng.uniform(-0.16, 0.16, (40_000, 3))
    inside = p[in_u(p)]
    assert len(inside) > 3_000
    assert covered(pieces, inside).all()
    surface = trimesh.sample.sample_surface(solid, 5_000, seed=1)[0]
    assert covered(pieces, surface).all()
    assert covered(pieces, solid.vertices).all()


def test_a_body_wholly_inside_the_solid_meets_a_piece():
    """A small box deep inside the U's base touches no triangle of the mesh; coal finds
    it overlapping one of the pieces (distance <= 0), and the single hull too."""
    solid = u_block()
    pieces = decompose.decompose(solid.vertices, solid.faces, tolerance=0.0, grids=((4, 2),))
    assert len(pieces) > 1
    inner = hull.box_points([0.02, 0.02, 0.02]) + [0.0, 0.0, -0.08]  # in the base
    assert in_u(inner).all()
    assert trimesh.proximity.signed_distance(solid, inner).min() > 0.005  # off the surface
    inner_hull = coal_hull(inner)
    gaps = [coal_distance(p.points, inner_hull) for p in pieces]
    assert min(gaps) <= 0


def test_decomposition_is_tighter_where_the_hull_is_loose():
    """The U's single hull covers its slot (above the slot's middle, its boundary is
    100 mm from the walls); the pieces add much less, and a point in the middle of the
    slot, 50 mm or more from the solid by its closed form, is outside them."""
    solid = u_block()
    single = decompose.decompose(solid.vertices, solid.faces, tolerance=0.0, grids=((1, 1),),
                                 refine=False)  # fmt: skip
    assert len(single) == 1 and single[0].added_m >= 0.05
    pieces = decompose.decompose(solid.vertices, solid.faces, tolerance=0.002)
    assert max(p.added_m for p in pieces) < single[0].added_m / 2
    slot_middle = np.array([[0.0, 0.0, 0.08]])
    assert not in_u(slot_middle).any() and not covered(pieces, slot_middle).any()


def test_an_open_shell_is_covered_on_its_surface():
    """An open mesh (a box without its top) has no solid: its surface is what is
    contained, for every grid."""
    box = trimesh.creation.box([0.2, 0.1, 0.1])
    top = box.face_normals[:, 2] > 0.9
    shell = trimesh.Trimesh(box.vertices, box.faces[~top], process=False)
    surface = trimesh.sample.sample_surface(shell, 3_000, seed=2)[0]
    for grid in decompose.GRIDS:
        pieces = decompose.decompose(shell.vertices, shell.faces, tolerance=0.0, grids=(grid,))
        assert covered(pieces, surface).all(), grid


@pytest.mark.slow
@pytest.mark.parametrize("name", ["baxter", "pr2", "talos", "dual_panda"])
def test_decomposed_robots_never_call_a_colliding_state_free(name):
    """The whole robot with its meshes in pieces (`geometry="auto"`), judged by Pinocchio
    + coal in float64 on the original geometry (the whole robot, by Pinocchio's joint
    tree and the robot's SRDF): uniform states, both sides of the judge's contact
    boundary and both sides of the checker's own, bisected to within 1e-4 rad; 0 states
    the judge finds colliding are called free."""
    from dlgjk_jax._src.bench.conservativeness import bisect_to_boundary
    from dlgjk_jax._src.robots import examples
    from dlgjk_jax.judges import PinocchioReference

    robot = dlgjk_jax.load_robot(f"example:{name}", geometry="auto")
    assert any("#" in c.name for c in robot.colliders)  # meshes in pieces
    judge = PinocchioReference(robot, geometry="whole", srdf=examples.example_srdf(name))
    rng = np.random.default_rng(11)
    q = rng.uniform(*robot.sample_range, (400, robot.n_joints))
    hit = judge.collides_any(q)
    ours = np.asarray(dlgjk_jax.exact_collides(robot, q.astype(np.float32)))
    assert hit.any() and (~hit).any() and ours.any() and (~ours).any()
    k = 24
    pick = lambda mask: q[mask][rng.integers(mask.sum(), size=k)]  # noqa: E731
    lo, hi = pick(~hit), pick(hit)  # the judge's boundary
    for _ in range(17):  # 2**-17 of a joint range: < 1e-4 rad on these robots
        mid = 0.5 * (lo + hi)
        mid_hit = judge.collides_any(mid)[:, None]
        lo, hi = np.where(mid_hit, lo, mid), np.where(mid_hit, mid, hi)
    own = bisect_to_boundary(robot, pick(~ours), pick(ours))  # the checker's boundary
    states = np.concatenate([q, lo, hi, *own])
    judged = judge.collides_any(states)
    called = np.asarray(dlgjk_jax.exact_collides(robot, states.astype(np.float32)))
    false_free = np.flatnonzero(judged & ~called)
    assert false_free.size == 0, f"{name}: false 'free' at states {false_free}"
    assert called[len(q) + k : len(q) + 2 * k].all(), "a contact the judge bracketed is free"


@pytest.mark.parametrize("grid", decompose.GRIDS)
def test_slivers_of_a_small_mesh_are_thickened_not_refused(grid):
    """A 10 cm tetrahedron cut by every grid: some cells hold slivers that Qhull calls
    flat; they are thickened into solids, and the pieces still hold the mesh."""
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    pieces = decompose.decompose(v, f, tolerance=0.0, grids=(grid,))
    rng = np.random.default_rng(1)
    w = rng.dirichlet(np.ones(4), 2_000)
    assert covered(pieces, np.concatenate([v, w @ v])).all()


def _torus():
    return trimesh.creation.torus(0.1, 0.04, major_sections=48, minor_sections=24)


@pytest.mark.parametrize("faces", ["outward", "half flipped", "two shells, one inverted"])
def test_no_point_of_the_solid_is_certified_outside(faces):
    """`cells.outside_by_rays` against closed forms: no point inside the solid (a torus,
    and a box overlapping it) is ever certified outside, whatever the triangles'
    orientation; points above it, and the middle of the hole, are."""
    torus = _torus()
    v, f = np.asarray(torus.vertices), np.asarray(torus.faces)
    if faces == "half flipped":
        f = np.where((np.arange(len(f)) % 2 == 0)[:, None], f[:, ::-1], f)
    if faces == "two shells, one inverted":
        box = trimesh.creation.box([0.06, 0.06, 0.06])
        box.apply_translation([0.1, 0, 0])  # overlaps the ring
        f = np.concatenate([f, np.asarray(box.faces)[:, ::-1] + len(v)])
        v = np.concatenate([v, np.asarray(box.vertices)])
    rng = np.random.default_rng(5)
    p = rng.uniform(-0.15, 0.15, (400, 3))
    inside = np.hypot(np.hypot(p[:, 0], p[:, 1]) - 0.1, p[:, 2]) < 0.039  # 1 mm in
    if faces == "two shells, one inverted":
        inside |= np.all(np.abs(p - [0.1, 0, 0]) < 0.03, axis=1)
    assert inside.sum() > 20
    assert not cells.outside_by_rays(v, f, p[inside], 1e-10).any()
    away = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.1], [0.0, -0.1, -0.08]])
    assert cells.outside_by_rays(v, f, away, 1e-10).all()


def test_octants_of_a_cube_hold_its_centre():
    """A cube cut by three planes through its centre: each octant's surface (three
    quarter faces) leaves the centre out of its hull, so only the corner rule (a cell
    corner that may lie inside the mesh joins the piece) keeps the solid covered."""
    cube = trimesh.creation.box([0.3, 0.3, 0.3])
    mesh = decompose._Mesh(cube.vertices, cube.faces, 64)
    tree = decompose._Tree(mesh)
    tree.split(0, 0, 0.0)
    for leaf in list(tree.cells):
        tree.split(leaf, 1, 0.0)
    for leaf in list(tree.cells):
        tree.split(leaf, 2, 0.0)
    pieces = [p for p in tree.pieces().values() if p is not None]
    assert len(pieces) == 8
    rng = np.random.default_rng(6)
    inside = rng.uniform(-0.15, 0.15, (5_000, 3))
    assert covered(pieces, inside).all()
    assert covered(pieces, np.zeros((1, 3))).all()
    leaves = [p._replace(leaf=n) for n, p in tree.pieces().items()]
    found = decompose.Decomposition(mesh.mean, mesh.axes, tuple(tree.nodes), leaves)
    assert decompose.covers(cube.vertices, cube.faces, found) is None
    without_centre = [p._replace(points=p.points[np.abs(p.points).max(1) > 1e-9]) for p in pieces]
    assert not covered(without_centre, np.zeros((1, 3))).all()  # the corner is what holds it


def test_a_refined_torus_holds_its_solid_and_not_its_hole():
    """Refinement from one cell (cuts across more than one axis) on a torus: the pieces
    hold every point of its solid by the closed form (1 mm inside it, where the faceted
    mesh is too: its facets lie within 0.4 mm of the smooth torus), and leave the middle
    of the hole out."""
    torus = _torus()
    v, f = np.asarray(torus.vertices), np.asarray(torus.faces)
    found = decompose.decomposition(v, f, tolerance=0.005, grids=((1, 1),))
    assert 4 <= len(found.pieces) <= decompose.MAX_PIECES
    assert len({n.axis for n in found.tree if n.axis >= 0}) >= 2
    assert decompose.covers(v, f, found) is None
    rng = np.random.default_rng(7)
    p = rng.uniform(-0.15, 0.15, (40_000, 3))
    solid = p[np.hypot(np.hypot(p[:, 0], p[:, 1]) - 0.1, p[:, 2]) < 0.039]
    assert covered(found.pieces, solid).all()
    assert not covered(found.pieces, np.zeros((1, 3))).any()


def test_overlapping_shells_of_either_orientation_are_covered():
    """Three boxes that overlap, one of them inside out, as one triangle soup: the pieces
    hold every point of their union (by its closed form), also where the shells overlap
    and a winding number would cancel."""
    rng = np.random.default_rng(8)
    v, f, boxes = [], [], []
    for k in range(3):
        size, centre = rng.uniform(0.05, 0.12, 3), rng.uniform(-0.03, 0.03, 3)
        box = trimesh.creation.box(size)
        box.apply_translation(centre)
        faces = np.asarray(box.faces)
        f.append((faces[:, ::-1] if k == 1 else faces) + sum(len(x) for x in v))
        v.append(np.asarray(box.vertices))
        boxes.append((centre, size / 2))
    v, f = np.concatenate(v), np.concatenate(f)
    found = decompose.decomposition(v, f, tolerance=0.0)
    assert decompose.covers(v, f, found) is None
    p = rng.uniform(-0.1, 0.1, (20_000, 3))
    inside = np.any([np.all(np.abs(p - c) <= h, axis=1) for c, h in boxes], axis=0)
    assert covered(found.pieces, p[inside]).all()
