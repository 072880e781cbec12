"""GJK against coal (distance and verdict), adversarial shapes, and finite differences."""

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dlgjk_jax
from dlgjk_jax.testing import coal_distance

gjk_mod = importlib.import_module("dlgjk_jax.geometry.gjk_distance")
ATOL = {np.float32: 5e-5, np.float64: 1e-9}  # m; float32 rounding on metre-scale shapes
FREE_TOL = {np.float32: 1e-5, np.float64: 1e-9}  # same as collision.free_tolerance


def rtol(dtype):
    """GJK's documented relative gap criterion (4.9e-4 in float32)."""
    return gjk_mod.RELATIVE_GAP_EPS * np.finfo(dtype).eps


batched = jax.jit(jax.vmap(dlgjk_jax.gjk))


def random_pairs(rng, n, points=20):
    scale = rng.uniform(0.02, 0.3, (n, 2, 1, 3))
    a = rng.normal(size=(n, points, 3)) * scale[:, 0]
    b = rng.normal(size=(n, points, 3)) * scale[:, 1] + rng.normal(size=(n, 1, 3)) * 0.35
    return a, b


def cube(center=(0, 0, 0), half=0.5, rot=None):
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    if rot is not None:
        corners = corners @ rot.T
    return corners + np.asarray(center)


def rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def adversarial_cases(rng):
    """(name, A, B) pairs that break naive GJK implementations."""
    r = rotation(rng)
    square = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    return [
        ("touching faces", cube(), cube((1.0, 0, 0))),
        ("touching edges", cube(), cube((1.0, 1.0, 0))),
        ("touching vertices", cube(), cube((1.0, 1.0, 1.0))),
        ("overlapping", cube(), cube((0.5, 0.2, 0.1))),
        ("nested", cube(), cube(half=0.2)),
        ("identical", cube(), cube()),
        ("duplicate points", np.repeat(cube(), 3, 0), np.repeat(cube((2.0, 0.3, 0)), 4, 0)),
        (
            "coplanar subsets",
            np.vstack([square, square + [0, 0, 0.5], [[0.5, 0.5, 0.5]]]),
            np.vstack([square, [[0.5, 0.5, -1.0]]]) + [0, 0, 1.2],
        ),
        ("parallel faces offset", cube(), cube((1.3, 0.4, 0.2))),
        ("far apart", cube(), cube((40.0, -30.0, 20.0))),
        ("millimetre gap", cube(half=0.05), cube((0.101, 0.0, 0.0), half=0.05)),
        ("rotated near contact", cube(rot=r), cube((1.2, 0.1, 0.0), rot=rotation(rng))),
        (
            "thin sliver",
            np.array([[0, 0, 0], [1, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]]),
            cube((0.5, 0.5, 0.0), half=0.2),
        ),
    ]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_random_pairs_match_coal(dtype):
    rng = np.random.default_rng(0)
    a, b = random_pairs(rng, 1500)
    a, b = a.astype(dtype), b.astype(dtype)
    res = jax.tree.map(np.asarray, batched(jnp.asarray(a), jnp.asarray(b)))
    ref = np.array([coal_distance(x, y) for x, y in zip(a, b, strict=True)])
    assert res.converged.all()
    np.testing.assert_allclose(res.distance, np.maximum(ref, 0), atol=ATOL[dtype], rtol=rtol(dtype))
    assert (res.distance_lower_bound <= np.maximum(ref, 0) + ATOL[dtype]).all()
    free = res.distance_lower_bound > FREE_TOL[dtype]
    assert not (free & (ref <= 0)).any(), "a false 'free' verdict"
    assert (free == (ref > 0))[np.abs(ref) > 4 * ATOL[dtype]].all()
    assert (ref > 0).mean() > 0.3 and (ref <= 0).mean() > 0.1  # both verdicts exercised


def pad(points, n):
    """Repeat the first point up to n rows (duplicates do not change a hull)."""
    return np.vstack([points, np.repeat(points[:1], n - len(points), 0)])


@pytest.mark.slow
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_adversarial_shapes(dtype):
    cases = adversarial_cases(np.random.default_rng(1))
    n = max(max(len(a), len(b)) for _, a, b in cases)
    a = np.stack([pad(a, n) for _, a, _ in cases]).astype(dtype)
    b = np.stack([pad(b, n) for _, _, b in cases]).astype(dtype)
    res = jax.tree.map(np.asarray, batched(jnp.asarray(a), jnp.asarray(b)))
    grad = jax.jit(jax.vmap(jax.grad(lambda p, q: dlgjk_jax.gjk(p, q).distance, argnums=(0, 1))))
    ga, gb = (np.asarray(g) for g in grad(jnp.asarray(a), jnp.asarray(b)))
    for i, (name, *_) in enumerate(cases):
        ref = max(coal_distance(a[i], b[i]), 0.0)
        tol = ATOL[dtype] * max(1.0, np.abs(b[i]).max())
        assert np.isfinite(res.distance[i]), name
        assert res.converged[i], name
        assert abs(res.distance[i] - ref) <= tol, (name, res.distance[i], ref)
        if ref <= 0:
            assert res.distance_lower_bound[i] <= FREE_TOL[dtype], name
        assert np.isfinite(ga[i]).all() and np.isfinite(gb[i]).all(), name


def test_witness_points_on_hulls():
    rng = np.random.default_rng(2)
    a, b = random_pairs(rng, 200)
    res = jax.tree.map(np.asarray, batched(jnp.asarray(a), jnp.asarray(b)))
    gap = np.linalg.norm(res.point_a - res.point_b, axis=-1)
    np.testing.assert_allclose(gap, res.distance, atol=1e-9)
    from scipy.spatial import ConvexHull

    for i in range(len(a)):
        for pts, w in ((a[i], res.point_a[i]), (b[i], res.point_b[i])):
            eq = ConvexHull(pts).equations
            assert (eq[:, :3] @ w + eq[:, 3] <= 1e-9).all()


@pytest.mark.slow
def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(3)
    a, b = random_pairs(rng, 40, points=8)
    dist = jax.jit(lambda p, q: dlgjk_jax.gjk(p, q).distance)
    grad = jax.jit(jax.grad(dist, argnums=(0, 1)))
    h = 1e-6
    checked = 0
    for x, y in zip(a, b, strict=True):
        if max(coal_distance(x, y), 0) < 1e-3:
            continue  # overlapping: distance is flat zero
        ga, gb = (np.asarray(g) for g in grad(jnp.asarray(x), jnp.asarray(y)))
        for arr, g, first in ((x, ga, True), (y, gb, False)):
            fd = np.zeros_like(arr)
            for idx in np.ndindex(arr.shape):
                plus, minus = arr.copy(), arr.copy()
                plus[idx] += h
                minus[idx] -= h
                args_p = (plus, y) if first else (x, plus)
                args_m = (minus, y) if first else (x, minus)
                fd[idx] = (
                    float(dist(*map(jnp.asarray, args_p))) - float(dist(*map(jnp.asarray, args_m)))
                ) / (2 * h)
            np.testing.assert_allclose(g, fd, atol=1e-6)
        checked += 1
    assert checked >= 20


def test_non_convergence_is_reported():
    rng = np.random.default_rng(4)
    a, b = random_pairs(rng, 200)
    one = jax.jit(jax.vmap(lambda p, q: dlgjk_jax.gjk(p, q, iterations=1)))
    res = jax.tree.map(np.asarray, one(jnp.asarray(a), jnp.asarray(b)))
    assert (~res.converged).sum() > 50
    ref = np.array([max(coal_distance(x, y), 0) for x, y in zip(a, b, strict=True)])
    assert (res.distance_lower_bound <= ref + 1e-9).all()  # the bound holds regardless
    assert (res.iterations <= 1).all()


def test_nan_input_is_not_free():
    a = cube()
    b = cube((3.0, 0, 0))
    b[2, 1] = np.nan
    res = single(jnp.asarray(a), jnp.asarray(b))
    assert not bool(res.converged)
    assert float(res.distance_lower_bound) == 0.0


coords = st.floats(-1.0, 1.0, allow_nan=False, width=64)
shape = st.lists(st.tuples(coords, coords, coords), min_size=4, max_size=12)


single = jax.jit(dlgjk_jax.gjk)


@settings(max_examples=60, deadline=None)
@given(shape, shape, st.tuples(coords, coords, coords))
def test_symmetry_and_translation_invariance(a, b, shift):
    a, b, shift = pad(np.array(a), 12), pad(np.array(b), 12) + [1.5, 0, 0], np.array(shift)
    d_ab = single(jnp.asarray(a), jnp.asarray(b))
    d_ba = single(jnp.asarray(b), jnp.asarray(a))
    d_sh = single(jnp.asarray(a + shift), jnp.asarray(b + shift))
    assert float(d_ab.distance) >= 0
    np.testing.assert_allclose(float(d_ab.distance), float(d_ba.distance), atol=1e-9)
    np.testing.assert_allclose(float(d_ab.distance), float(d_sh.distance), atol=1e-9)


def test_module_constants():
    assert gjk_mod.DEFAULT_ITERATIONS >= 16


@pytest.mark.slow
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_gjk_batch_matches_coal_and_reports_like_gjk(dtype):
    """The compacted batch gives coal's distances, and the per-query iteration counts
    and flags of `vmap(gjk)` (each query runs the same iterations)."""
    rng = np.random.default_rng(5)
    a, b = random_pairs(rng, 1200)
    a, b = jnp.asarray(a.astype(dtype)), jnp.asarray(b.astype(dtype))
    staged = jax.jit(lambda x, y: gjk_mod.gjk_batch(x, y, first_stage=2, bucket_divisor=8))
    res = jax.tree.map(np.asarray, staged(a, b))
    plain = jax.tree.map(np.asarray, batched(a, b))
    assert (plain.iterations > 2).mean() > 0.3  # the compacted stage does real work
    ref = np.array([coal_distance(x, y) for x, y in zip(np.asarray(a), np.asarray(b), strict=True)])
    np.testing.assert_allclose(res.distance, np.maximum(ref, 0), atol=ATOL[dtype], rtol=rtol(dtype))
    np.testing.assert_array_equal(res.iterations, plain.iterations)
    np.testing.assert_array_equal(res.converged, plain.converged)
    free = res.distance_lower_bound > FREE_TOL[dtype]
    assert not (free & (ref <= 0)).any(), "a false 'free' verdict"


@pytest.mark.slow
def test_gjk_batch_non_convergence_and_gradient():
    rng = np.random.default_rng(6)
    a, b = (jnp.asarray(x) for x in random_pairs(rng, 300))
    capped = jax.tree.map(np.asarray, gjk_mod.gjk_batch(a, b, iterations=3, first_stage=1))
    assert (~capped.converged).sum() > 20 and (capped.iterations <= 3).all()
    grad_batch = jax.grad(lambda x, y: gjk_mod.gjk_batch(x, y).distance.sum(), argnums=(0, 1))
    grad_plain = jax.vmap(jax.grad(lambda x, y: dlgjk_jax.gjk(x, y).distance, argnums=(0, 1)))
    for g1, g2 in zip(jax.jit(grad_batch)(a, b), jax.jit(grad_plain)(a, b), strict=True):
        np.testing.assert_allclose(np.asarray(g1), np.asarray(g2), atol=1e-9)


def test_separated_distances_within_5e5_plus_1e4_d_of_coal():
    """Separated pairs from touching to 8 m apart: float32 distances within 5e-5 m +
    1e-4 d of coal's float64 ones (a far pair must not stop at a loose relative gap)."""
    rng = np.random.default_rng(7)
    a, b = random_pairs(rng, 600)
    direction = rng.normal(size=(600, 1, 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    b = b + direction * rng.uniform(0.0, 8.0, (600, 1, 1))
    res = jax.tree.map(
        np.asarray, batched(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32))
    )
    ref = np.array([coal_distance(x, y) for x, y in zip(a, b, strict=True)])
    sep = ref > 1e-3
    assert sep.sum() > 400 and ref.max() > 6.0
    err = np.abs(res.distance - ref)[sep]
    assert (err <= 5e-5 + 1e-4 * ref[sep]).all(), err.max()
    assert (res.distance_lower_bound[sep] <= ref[sep] + 5e-5).all()
