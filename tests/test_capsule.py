"""Bounding capsules: containment, segment distance against brute force, and the lower
bound against coal's distances of the hulls they enclose."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dlgjk_jax._src.geometry import capsule
from dlgjk_jax.judges import coal_hull


def _clouds(rng, n):
    """Point clouds: stretched Gaussian blobs, boxes and a few flat-ish sets."""
    out = []
    for k in range(n):
        pts = rng.normal(size=(40, 3)) * rng.uniform(0.01, 0.4, 3)
        if k % 3 == 1:
            pts = rng.uniform(-1, 1, (8, 3)) * rng.uniform(0.01, 0.3, 3)
        out.append(pts + rng.normal(size=3))
    return out


def test_fit_capsule_contains_hull(rng):
    for pts in _clouds(rng, 30):
        p0, p1, radius = capsule.fit_capsule(pts)
        # vertices and random points of the hull (convex combinations) are inside
        w = rng.dirichlet(np.ones(len(pts)), 200)
        for x in (pts, w @ pts):
            assert capsule._point_segment(x, p0, p1).max() <= radius


def test_fit_capsule_is_tight_for_a_cylinder():
    """A cylinder along z (radius 0.05, length 0.4): the capsule's radius is the
    cylinder's (not the bounding sphere's 0.206)."""
    from dlgjk_jax._src.geometry.hull import cylinder_points

    p0, p1, radius = capsule.fit_capsule(cylinder_points(0.05, 0.4))
    assert radius < 0.05 / np.cos(np.pi / 16) + 1e-9  # the prism's circumradius
    np.testing.assert_allclose(sorted([p0[2], p1[2]]), [-0.2, 0.2], atol=1e-12)


def _brute_segment_distance(p0, p1, q0, q1, steps=2001):
    """Upper bound within (|p1 - p0| / steps) of the true distance: points of the first
    segment on a grid, each against the second segment exactly (float64)."""
    s = np.linspace(0, 1, steps)[:, None]
    a = p0 + s * (p1 - p0)
    d = q1 - q0
    t = np.clip((a - q0) @ d / (d @ d), 0, 1) if d @ d > 0 else np.zeros(len(s))
    return np.linalg.norm(a - (q0 + t[:, None] * d), axis=1).min()


def test_segment_distance_against_brute_force(rng):
    n = 300
    p0, q0 = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    p1, q1 = p0 + rng.normal(size=(n, 3)), q0 + rng.normal(size=(n, 3))
    p1[:60] = p0[:60] + (q1[:60] - q0[:60]) * (1 + 1e-7 * rng.normal(size=(60, 1)))  # parallel
    p1[60:80] = p0[60:80]  # a point against a segment
    q1[80:100] = q0[80:100]  # a segment against a point
    p1[100:110], q1[100:110] = p0[100:110], q0[100:110]  # two points
    ours = np.asarray(  # x64 is on (conftest)
        jax.jit(jax.vmap(capsule.segment_distance))(
            *(jnp.asarray(x, jnp.float64) for x in (p0, p1, q0, q1))
        )
    )
    for i in range(n):
        brute = _brute_segment_distance(p0[i], p1[i], q0[i], q1[i])
        step = np.linalg.norm(p1[i] - p0[i]) / 2000
        assert ours[i] <= brute + 1e-12
        assert ours[i] >= brute - step - 1e-12


def test_lower_bound_never_exceeds_coal_distance(rng):
    """float32 capsule bounds of posed hull pairs stay below coal's float64 distance
    of the same hulls, including near contact."""
    coal = pytest.importorskip("coal")

    clouds = _clouds(rng, 60)
    fitted = [capsule.fit_capsule(p) for p in clouds]
    bound = jax.jit(capsule.lower_bound)
    tight = 0
    for i in range(0, 60, 2):
        a, b = clouds[i], clouds[i + 1]
        for shift in (0.0, 0.3, 1.0):
            b_s = b + shift * (a.mean(0) - b.mean(0))  # bring b closer to a
            (pa0, pa1, ra), (pb0, pb1, rb) = fitted[i], fitted[i + 1]
            offset = shift * (a.mean(0) - b.mean(0))
            seg_a = jnp.asarray(np.stack([pa0, pa1]), jnp.float32)
            seg_b = jnp.asarray(np.stack([pb0, pb1]) + offset, jnp.float32)
            scale = float(max(np.abs(a).max(), np.abs(b_s).max()))
            low = float(bound(seg_a, jnp.float32(ra), seg_b, jnp.float32(rb), scale))
            req = coal.DistanceRequest()
            exact = coal.distance(
                coal_hull(a),
                coal.Transform3s(),
                coal_hull(b_s),
                coal.Transform3s(),
                req,
                coal.DistanceResult(),
            )
            assert low <= max(exact, 0.0) + 1e-9
            tight += low > 0.5 * exact > 0
    assert tight > 5  # the bound is not vacuous
