"""Bounded colliders contain the original shapes (checked with Qhull's facet planes of
the result and with coal's distances), stay within their vertex bound, and stay close."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from dlgjk_jax._src.geometry import hull
from dlgjk_jax.judges import coal_hull

CONTAIN_ATOL_M = 1e-12  # rounding of Qhull's plane equations on ~0.1 m shapes


def outside_distance(vertices, points):
    """Largest signed distance of `points` outside conv(vertices) (<= 0: inside)."""
    eq = ConvexHull(vertices).equations  # unit normals, n.x + c <= 0 inside
    return float((points @ eq[:, :3].T + eq[:, 3]).max())


def fibonacci_sphere(n, radius):
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z**2)
    phi = np.pi * (1 + 5**0.5) * i
    return radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


def link_mesh(rng, n):
    """A link-like surface (ellipsoid, every point a hull vertex), rotated and moved."""
    p = fibonacci_sphere(n, 1.0) * [0.03, 0.04, 0.15]
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return p @ q.T + rng.uniform(-0.5, 0.5, 3)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("max_vertices", [16, 32, 64])
def test_bounded_hull_contains_the_original_within_the_bound(seed, max_vertices):
    rng = np.random.default_rng(seed)
    pts = link_mesh(rng, 3000) if seed % 2 else fibonacci_sphere(1500, 0.07) + seed
    out = hull.bounded_hull(pts, max_vertices=max_vertices)
    assert len(ConvexHull(pts).vertices) > max_vertices  # the bound is exercised
    assert len(out) <= max_vertices
    assert outside_distance(out, pts) <= CONTAIN_ATOL_M
    ratio = ConvexHull(out).volume / ConvexHull(pts).volume
    assert 1 <= ratio < {16: 1.7, 32: 1.35, 64: 1.15}[max_vertices], ratio


def test_small_hulls_are_kept_exactly():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (12, 3))
    out = hull.bounded_hull(pts)
    want = pts[np.sort(ConvexHull(pts).vertices)]
    np.testing.assert_array_equal(out, want)


def test_distance_to_the_simplified_shape_never_exceeds_the_original():
    """Containment seen by coal: the GJK distance from outside points to the simplified
    hull is at most the distance to the original hull (so 'free' there is free here)."""
    coal = pytest.importorskip("coal")
    rng = np.random.default_rng(3)
    pts = link_mesh(rng, 2000)
    out = hull.bounded_hull(pts, max_vertices=32)

    original, simplified = coal_hull(pts), coal_hull(out)
    probe = coal.Sphere(0.005)
    outside = 0
    for center in pts.mean(0) + rng.normal(size=(200, 3)) * 0.2:
        tf = coal.Transform3s()
        tf.setTranslation(center)
        d = []
        for s in (original, simplified):
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            d.append(coal.distance(s, coal.Transform3s(), probe, tf, req, res))
        assert d[1] <= d[0] + 1e-7
        outside += d[0] > 0
    assert outside > 100  # most probes are outside, where the distances are compared


def test_primitives_circumscribe_the_coal_hull():
    box = hull.box_points([0.1, 0.2, 0.3])
    np.testing.assert_allclose(np.abs(box).max(0), [0.05, 0.1, 0.15])
    cyl = hull.cylinder_points(0.05, 0.4, sides=16)
    # every point of the cylinder (its rim and axis ends) is inside the prism
    rim = np.stack([0.05 * np.cos(t := np.linspace(0, 2 * np.pi, 721)), 0.05 * np.sin(t)], -1)
    rim = np.concatenate([np.c_[rim, np.full(len(t), -0.2)], np.c_[rim, np.full(len(t), 0.2)]])
    assert outside_distance(cyl, rim) <= CONTAIN_ATOL_M
    assert len(cyl) == 32
    ball = hull.sphere_points(0.08, max_vertices=64)
    assert len(ball) <= 64
    eq = ConvexHull(ball).equations
    assert (-eq[:, 3]).min() >= 0.08  # every facet at least the radius from the centre
    assert outside_distance(ball, fibonacci_sphere(5000, 0.08)) <= CONTAIN_ATOL_M


def test_bad_input_raises():
    with pytest.raises(ValueError, match="max_vertices"):
        hull.bounded_hull(np.eye(4, 3), max_vertices=7)
    with pytest.raises(ValueError, match="finite"):
        hull.bounded_hull(np.full((5, 3), np.nan))
    with pytest.raises(ValueError, match="positive"):
        hull.box_points([0.1, 0.0, 0.1])
