"""Signed distance (GJK outside, EPA's penetration depth inside), judged by closed forms
(axis-aligned boxes), coal's EPA in float64, and central finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import signed_distance, signed_distances

coal = pytest.importorskip("coal")
from dlgjk_jax.judges import coal_hull, hull_judge  # noqa: E402

_batched = jax.jit(jax.vmap(signed_distance))
PAIRS, VERTICES = 2048, 24
"""Every batch of pairs in this module is padded to PAIRS pairs of VERTICES points
(`batched`), so its tests share one compiled kernel per dtype."""


def batched(a, b):
    """`vmap(signed_distance)` of (n, m, 3) point sets a and b (n <= PAIRS, m <=
    VERTICES): each set padded with its first point, the batch with copies of its first
    pair (both harmless, `_padded`), and the result cut back to the n pairs."""
    n = len(a)
    a, b = (np.array([_padded(x, VERTICES) for x in side]) for side in (a, b))
    a, b = (np.concatenate([side, np.repeat(side[:1], PAIRS - n, 0)]) for side in (a, b))
    return jax.tree.map(lambda x: x[:n], _batched(a, b))


def box(lo, hi):
    """(8, 3) corners of the axis-aligned box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def coal_signed(a, b, *, witnesses=False):
    """coal's signed distance (negative inside: its EPA) between the hulls of a and b,
    float64, tolerances tightened well below the test's; with its witness points."""
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.gjk_tolerance, req.epa_tolerance, req.epa_max_iterations = 1e-10, 1e-10, 1000
    d = coal.distance(coal_hull(a), coal.Transform3s(), coal_hull(b), coal.Transform3s(), req, res)
    if witnesses:
        return d, np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
    return d


def rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def overlapping_pairs(rng, n=2000, vertices=24):
    """n pairs of convex point sets (n, vertices, 3) that overlap by coal, from shallow
    to deep: rotated boxes, random hulls of 8 to 24 points, slivers (one axis 1 mm or
    less thick), and identical shapes. Returns (a, b, coal's signed distances)."""
    out_a, out_b, ref = [], [], []
    while len(ref) < n:
        kind = len(ref) % 4
        m = rng.integers(8, vertices + 1)
        if kind == 0:  # rotated boxes
            a = box(-rng.uniform(0.02, 0.3, 3), rng.uniform(0.02, 0.3, 3)) @ rotation(rng).T
            b = box(-rng.uniform(0.02, 0.3, 3), rng.uniform(0.02, 0.3, 3)) @ rotation(rng).T
        elif kind == 1:  # random hulls
            a = rng.normal(size=(m, 3)) * rng.uniform(0.02, 0.3, 3)
            b = rng.normal(size=(m, 3)) * rng.uniform(0.02, 0.3, 3)
        elif kind == 2:  # a sliver against a hull
            a = rng.normal(size=(m, 3)) * np.array([0.2, 0.2, rng.uniform(1e-5, 1e-3)])
            a = a @ rotation(rng).T
            b = rng.normal(size=(m, 3)) * rng.uniform(0.02, 0.3, 3)
        else:  # identical shapes, then one moved a little
            a = rng.normal(size=(m, 3)) * rng.uniform(0.02, 0.3, 3)
            b = a.copy()
        shift = rng.normal(size=3) * (
            0 if kind == 3 and rng.random() < 0.5 else rng.uniform(0, 0.2)
        )
        b = b + shift
        a, b = _padded(a, vertices), _padded(b, vertices)
        d = coal_signed(a, b)
        if d < 0:
            out_a.append(a), out_b.append(b), ref.append(d)
    return np.array(out_a), np.array(out_b), np.array(ref)


def _padded(p, n):
    """(n, 3): p's points, its first repeated (harmless to both GJK and coal)."""
    return np.concatenate([p, np.repeat(p[:1], n - len(p), 0)])


def test_axis_aligned_boxes_match_the_closed_form():
    """Two overlapping axis-aligned boxes: C is a box, the depth is the least overlap
    of the six ways out, and the normal is that axis."""
    rng = np.random.default_rng(0)
    a, b, depth = [], [], []
    while len(depth) < 300:
        lo, lo2 = rng.uniform(-1, 0, 3), rng.uniform(-1, 0.5, 3)
        hi, hi2 = lo + rng.uniform(0.01, 1, 3), lo2 + rng.uniform(0.01, 1, 3)
        ways = np.concatenate([hi - lo2, hi2 - lo])
        if (np.minimum(hi, hi2) - np.maximum(lo, lo2) > 0).all():
            a.append(box(lo, hi)), b.append(box(lo2, hi2)), depth.append(ways.min())
    res = batched(np.array(a), np.array(b))
    np.testing.assert_allclose(-np.asarray(res.signed_distance), depth, atol=1e-12)
    assert np.asarray(res.converged).all() and (np.asarray(res.distance_lower_bound) == 0).all()
    gap = np.asarray(res.point_a - res.point_b)
    np.testing.assert_allclose(np.linalg.norm(gap, axis=1), depth, atol=1e-12)
    assert (np.count_nonzero(np.abs(gap) > 1e-12, axis=1) <= 1).all()  # along one axis


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_depth_matches_coal_on_2000_overlapping_pairs(dtype):
    a, b, ref = overlapping_pairs(np.random.default_rng(1))
    res = batched(a.astype(dtype), b.astype(dtype))
    sd = np.asarray(res.signed_distance, np.float64)
    err = np.abs(sd - ref)
    bound = 1e-4 + 1e-3 * np.abs(ref)
    assert (err <= bound).all(), (err.max(), np.flatnonzero(err > bound)[:10])
    assert (sd <= 0).all()  # the sign never lies
    assert np.mean(np.asarray(res.converged)) > 0.99
    # the witnesses span the depth: point_a - point_b has its length
    span = np.linalg.norm(np.asarray(res.point_a - res.point_b, np.float64), axis=1)
    np.testing.assert_allclose(span, -sd, atol=1e-4 if dtype == np.float32 else 1e-9)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_sign_never_lies_near_contact(dtype):
    """Pairs moved to within micrometres of contact, from both sides: no pair coal finds
    overlapping is positive, and none whose certified lower bound exceeds 10 um is
    negative; outside, the distance is GJK's (coal within 1e-4 m)."""
    rng = np.random.default_rng(2)
    n = 600
    a = rng.normal(size=(n, 16, 3)) * rng.uniform(0.05, 0.3, (n, 1, 3))
    b = rng.normal(size=(n, 16, 3)) * rng.uniform(0.05, 0.3, (n, 1, 3))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    b = b + direction[:, None] * 2.0  # apart
    # move b back along coal's nearest points, to contact, then by a small offset of
    # either sign
    offset = rng.choice([-1, 1], n) * 10.0 ** rng.uniform(-7, -3, n)
    for i in range(n):
        d, pa, pb = coal_signed(a[i], b[i], witnesses=True)
        b[i] -= (pb - pa) / d * (d + offset[i])
    ref = np.array([coal_signed(a[i], b[i]) for i in range(n)])
    res = batched(a.astype(dtype), b.astype(dtype))
    sd, lower = np.asarray(res.signed_distance), np.asarray(res.distance_lower_bound)
    assert not ((ref < 0) & (sd > 0)).any(), "an overlapping pair called apart"
    assert not ((lower > 1e-5) & (sd < 0)).any(), "a certified separation called inside"
    assert (ref < 0).sum() > 100 and (ref > 1e-5).sum() > 100
    np.testing.assert_allclose(sd, ref, atol=1e-4 + 1e-3 * 1e-3)


def _fd_gradient(f, x, h=1e-6):
    out = np.zeros_like(x)
    for i in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[i] = h
        out[i] = (f(x + e) - f(x - e)) / (2 * h)
    return out


@pytest.mark.parametrize("inside", [True, False], ids=["inside", "outside"])
def test_gradients_match_central_differences(inside):
    """float64, generic (smooth) states: the gradient of the signed distance w.r.t. both
    point sets matches central differences, inside and outside."""
    rng = np.random.default_rng(3 + inside)
    grad = jax.jit(jax.grad(lambda a, b: signed_distance(a, b).signed_distance, argnums=(0, 1)))
    value = jax.jit(lambda a, b: signed_distance(a, b).signed_distance)
    checked = 0
    while checked < 20:
        a = rng.normal(size=(12, 3)) * 0.1
        b = rng.normal(size=(12, 3)) * 0.1 + rng.normal(size=3) * (0.05 if inside else 0.5)
        d = float(value(a, b))
        if (d < -1e-3) != inside or abs(d) < 1e-3:
            continue
        ga, gb = grad(a, b)
        fa = _fd_gradient(lambda x, b=b: float(value(x, b)), a)
        fb = _fd_gradient(lambda x, a=a: float(value(a, x)), b)
        np.testing.assert_allclose(np.asarray(ga), fa, atol=1e-6)
        np.testing.assert_allclose(np.asarray(gb), fb, atol=1e-6)
        checked += 1


def test_bad_input_is_nan_or_an_error_never_apart():
    a = box([0, 0, 0], [1, 1, 1])
    bad = a.copy()
    bad[3, 1] = np.nan
    one = jax.jit(signed_distance)
    res = one(bad, a + 3.0)
    assert np.isnan(res.signed_distance) and not res.converged and res.distance_lower_bound == 0
    with pytest.raises(ValueError, match="points_b"):
        signed_distance(a, a[:, :2])
    with pytest.raises(ValueError, match="tolerance"):
        signed_distance(a, a, tolerance=-1.0)
    res = jax.jit(lambda t: signed_distance(a, a + 0.5, tolerance=t))(jnp.nan)  # traced
    assert not res.converged and res.signed_distance <= 0


@pytest.mark.parametrize("name", ["four_arm"])
def test_robot_signed_distances_match_coal_on_our_hulls(name):
    """Every checked collider pair at random float32 states: coal (float64, our hulls, its
    EPA inside) within 1e-4 m + 1e-3 of the depth; the per-arm-pair minimum; jax.grad in
    q finite (values and gradient from one compiled kernel)."""
    robot = dlgjk_jax.load_robot(name)
    rng = np.random.default_rng(4)
    q = rng.uniform(*robot.sample_range, (8, robot.n_joints)).astype(np.float32)

    def cost(x):
        res = signed_distances(robot, x)
        return jnp.sum(jnp.minimum(res.collider_pairs, 0)), res

    (_, got), g = jax.jit(jax.value_and_grad(cost, has_aux=True))(q)
    judge = hull_judge(robot)
    ref = np.array([judge.collider_pair_distances(s) for s in q])
    sd = np.asarray(got.collider_pairs, np.float64)
    assert sd.shape == ref.shape and (ref < 0).any()
    np.testing.assert_allclose(sd, ref, atol=1e-4, rtol=1e-3)
    assert not ((ref < 0) & (sd > 0)).any()
    _, _, owner = dlgjk_jax.collider_pair_table(robot)
    for p in range(len(robot.pairs)):
        np.testing.assert_array_equal(got.arm_pairs[:, p], sd[:, owner == p].min(1))
    g = np.asarray(g)
    assert np.isfinite(g).all() and np.abs(g).max() > 0
    with pytest.raises(ValueError, match="signed_distances"):
        signed_distances(robot, q[:, :-1])
