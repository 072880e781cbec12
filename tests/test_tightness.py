"""How much each collider adds to the shape it contains (`Collider.added_m`,
`hull.containing_hull`), judged by coal's distances in float64 from the collider's
vertices to the original shape (a coal hull of the mesh, coal's own sphere and
cylinder); the native kernel's scan of a collider padded to a wider table; and what
`dlgjk robot` prints of it."""

import contextlib
import io
import json

import jax
import numpy as np
import pytest

coal = pytest.importorskip("coal", reason="coal is in the 'test' extra")

import dlgjk_jax  # noqa: E402
from dlgjk_jax import cli  # noqa: E402
from dlgjk_jax._src.geometry import hull  # noqa: E402
from dlgjk_jax.judges import coal_hull  # noqa: E402

from .helpers import run_cli  # noqa: E402


def coal_farthest(vertices, shape, pose=None) -> float:
    """The largest coal distance from a vertex of `vertices` to the coal `shape`, metres
    (a vertex as a 1e-12 m sphere): the Hausdorff distance of their hull from it."""
    tf = coal.Transform3s() if pose is None else pose
    worst = 0.0
    for x in np.asarray(vertices, np.float64):
        res = coal.DistanceResult()
        ball = coal.Transform3s(np.eye(3), x)
        d = coal.distance(shape, tf, coal.Sphere(1e-12), ball, coal.DistanceRequest(), res)
        worst = max(worst, d + 1e-12)
    return worst


def ellipsoid_cloud(rng, n):
    """An elongated point cloud whose hull has many more than 64 vertices."""
    return rng.normal(size=(n, 3)) * [0.03, 0.05, 0.15] + rng.uniform(-1, 1, 3)


@pytest.mark.parametrize("max_vertices", [12, 32, 64, 256])
def test_containing_hull_reports_its_hausdorff_distance_from_the_mesh(max_vertices):
    """The reported distance is coal's largest vertex distance from the mesh's hull
    (to 1e-9 m), and more vertices never add more: 0 once the hull's own vertices fit."""
    rng = np.random.default_rng(max_vertices)
    pts = ellipsoid_cloud(rng, 4000)
    vertices, added = hull.containing_hull(pts, max_vertices=max_vertices)
    assert len(vertices) <= max_vertices
    assert added == pytest.approx(coal_farthest(vertices, coal_hull(pts)), abs=1e-9)
    assert hull.added_distance(vertices, pts) == pytest.approx(added, abs=1e-12)
    if max_vertices >= 64:
        assert added < 0.01  # 4,000 points: a tight hull
    own = len(hull.bounded_hull(pts, max_vertices=100_000))
    assert hull.containing_hull(pts, max_vertices=own)[1] == 0.0


@pytest.mark.parametrize("radius", [0.01, 0.3])
@pytest.mark.parametrize("max_vertices", [8, 64, 256])
def test_sphere_polytope_contains_the_sphere_and_adds_what_coal_measures(radius, max_vertices):
    points = hull.sphere_points(radius, max_vertices=max_vertices)
    assert len(points) <= max_vertices
    sphere = coal.Sphere(radius)
    from scipy.spatial import ConvexHull

    eq = ConvexHull(points).equations
    assert (-eq[:, 3]).min() >= radius  # every facet plane lies outside the sphere
    added = float(np.linalg.norm(points, axis=1).max() - radius)
    assert added == pytest.approx(coal_farthest(points, sphere), abs=1e-9)
    assert added <= (0.016 if max_vertices == 256 else 1.0) * radius


def test_urdf_colliders_report_what_coal_measures(tmp_path):
    """A URDF with a sphere, a cylinder and a box: each collider's `added_m` is coal's
    largest distance from its vertices to the primitive (coal's own sphere/cylinder)."""
    urdf = tmp_path / "prims.urdf"
    urdf.write_text(
        """<robot name="prims">
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <link name="a"><collision><geometry><sphere radius="0.12"/></geometry></collision></link>
  <link name="b"><collision><geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""
    )
    robot = dlgjk_jax.load_robot(urdf, arms={"a": "a", "b": "b"})
    by_link = {robot.links[c.link].name: c for c in robot.colliders}
    assert by_link["base"].added_m == 0.0
    shapes = {"a": coal.Sphere(0.12), "b": coal.Cylinder(0.05, 0.3)}
    for name, shape in shapes.items():
        c = by_link[name]
        assert c.added_m > 0
        assert c.added_m == pytest.approx(coal_farthest(c.points, shape), abs=1e-9), name
    rc, out, err = run_cli(["robot", str(urdf), "--arms", "a=a", "--arms", "b=b", "--json"])
    assert rc == 0, err
    rows = {r["link"]: r for r in json.loads(out)["links"]}
    for name in ("a", "b"):
        assert rows[name]["added_mm"] == pytest.approx(1e3 * by_link[name].added_m, abs=1e-3)
    rc, out, err = run_cli(["robot", str(urdf), "--arms", "a=a", "--arms", "b=b"])
    top = max(by_link.values(), key=lambda c: c.added_m)
    assert f"{1e3 * top.added_m:.2f} mm, at {robot.links[top.link].name}" in out
    coarse = dlgjk_jax.load_robot(urdf, arms={"a": "a", "b": "b"}, max_vertices=16)
    tight = {robot.links[c.link].name: c.added_m for c in robot.colliders}
    assert all(
        c.added_m >= tight[coarse.links[c.link].name] for c in coarse.colliders
    )  # fewer vertices never add less
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as refused:
        cli.main(["robot", str(urdf), "--arms", "a=a", "--max-vertices", "4"])
    assert refused.value.code == 2 and "--max-vertices: must be >= 8" in err.getvalue()


def test_native_scan_of_a_small_collider_in_a_wide_table_equals_the_reference():
    """A box padded to a 256-vertex table (its first corner repeated, as
    `collider_tables` pads) against a 256-vertex ball: the native kernel, which scans
    the box's 8 corners only, gives the pure-JAX kernel's verdicts and distances, and
    coal's distances."""
    from dlgjk_jax._src.geometry.native_library import native_unavailable_reason
    from dlgjk_jax._src.geometry.posed import posed_gjk

    if native_unavailable_reason():
        pytest.skip(native_unavailable_reason())
    box = hull.box_points([0.2, 0.1, 0.3])
    ball = hull.sphere_points(0.1, max_vertices=256)
    table = np.stack([np.concatenate([box, np.repeat(box[:1], 248, 0)]), ball])
    rng = np.random.default_rng(5)
    m = 200
    trans_b = rng.uniform(-0.4, 0.4, (m, 3))
    rot = np.tile(np.eye(3), (m, 1, 1))
    args = (table, np.zeros(m, np.int32), rot, np.zeros((m, 3)), np.ones(m, np.int32), rot,
            trans_b)  # fmt: skip
    native = posed_gjk(*args, backend="native")
    reference = jax.jit(lambda *a: posed_gjk(*a, backend="jax"))(*args)
    np.testing.assert_allclose(native.distance, reference.distance, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(native.ia) < 8, True)  # only real corners
    box_hull, ball_hull = coal_hull(box), coal_hull(ball)
    judge = np.array([
        coal.distance(box_hull, coal.Transform3s(), ball_hull, coal.Transform3s(np.eye(3), t),
                      coal.DistanceRequest(), coal.DistanceResult())
        for t in trans_b
    ])  # fmt: skip
    free = judge > 1e-6
    np.testing.assert_allclose(np.asarray(native.distance)[free], judge[free], atol=1e-7)
    # coal signs overlaps negative; a bound never exceeds the distance
    assert not (np.asarray(native.lower_bound) > np.maximum(judge, 0) + 1e-9).any()
