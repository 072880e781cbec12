"""GJK against coal (distance and verdict), adversarial shapes, and finite differences."""

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dlgjk_jax
from dlgjk_jax.judges import coal_distance

gjk_mod = importlib.import_module("dlgjk_jax._src.geometry.gjk_distance")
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
    capped_batch = jax.jit(lambda x, y: gjk_mod.gjk_batch(x, y, iterations=3, first_stage=1))
    capped = jax.tree.map(np.asarray, capped_batch(a, b))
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


def near_contact_pairs(rng, n):
    """(A, B), float32 (n, 16, 3) each: a slab B (0.6 x 0.6 x 0.05 m, top face at z = 0)
    and a small polytope A whose lowest vertex is 2e-5 to 2e-4 m above that face's
    plane (half of them with a flattened, nearly parallel bottom face), the pair then
    rotated and moved 0.5 to 1 m from the origin: float32 contact at metre scale."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    out_a, out_b = [], []
    for _ in range(n):
        b = corners * [0.3, 0.3, 0.025] - [0, 0, 0.025]
        a = rng.normal(size=(16, 3)) * rng.uniform(0.02, 0.15)
        if rng.uniform() < 0.5:
            a[:, 2] = np.abs(a[:, 2]) * rng.uniform(0.2, 1.0)
            low = a[:, 2] < np.quantile(a[:, 2], 0.3)
            a[low, 2] = rng.uniform(0, 1e-6, low.sum())
        a[:, :2] += rng.uniform(-0.25, 0.25, 2)
        a[:, 2] += rng.uniform(2e-5, 2e-4) - a[:, 2].min()
        r, t = rotation(rng), rng.normal(size=3)
        t *= rng.uniform(0.5, 1.0) / np.linalg.norm(t)
        out_a.append(a @ r.T + t)
        out_b.append(pad(b @ r.T + t, 16))
    return np.stack(out_a).astype(np.float32), np.stack(out_b).astype(np.float32)


def test_near_contact_faces_are_certified_free():
    """A vertex or a nearly parallel face 2e-5 to 2e-4 m from a large face, at metre
    scale in float32: GJK converges and certifies every pair free that coal puts more
    than free tolerance + gap tolerance apart, with distances within 2 um of coal's.
    (A search direction taken as lam @ vertices, off by eps |vertex| / d near contact,
    left a third of these uncertified and some not converged.)"""
    a, b = near_contact_pairs(np.random.default_rng(8), 200)
    res = jax.tree.map(np.asarray, batched(jnp.asarray(a), jnp.asarray(b)))
    ref = np.array([coal_distance(x, y) for x, y in zip(a, b, strict=True)])
    assert ref.min() > 2e-5
    assert res.converged.all()
    assert (res.distance_lower_bound > FREE_TOL[np.float32]).all()
    assert (res.distance_lower_bound <= ref + 1e-7).all()
    np.testing.assert_allclose(res.distance, ref, atol=2e-6)


@pytest.mark.slow
def test_pairs_far_from_the_origin_keep_a_valid_certificate():
    """The same near-contact pairs moved about 1.8 km from the origin (coordinates on a
    2^-13 m grid, so the float32 inputs are exact): GJK works in the pair's own frame,
    so at a metre-scale tolerance every pair converges, no lower bound exceeds coal's
    distance, and the verdicts are coal's. (In world coordinates the support products
    carry eps * 1 km of rounding: a quarter of these bounds exceeded the distance.)"""
    a, b = near_contact_pairs(np.random.default_rng(9), 150)
    grid, offset = 2.0**-13, np.array([1024.0, -1024.0, 1024.0])
    a = (np.round(a / grid) * grid + offset).astype(np.float32)
    b = (np.round(b / grid) * grid + offset).astype(np.float32)
    tol = gjk_mod.TOLERANCE_EPS * np.finfo(np.float32).eps  # default_tolerance at 1 m
    far = jax.jit(jax.vmap(lambda x, y: dlgjk_jax.gjk(x, y, tolerance=tol)))
    res = jax.tree.map(np.asarray, far(jnp.asarray(a), jnp.asarray(b)))
    ref = np.array([coal_distance(x, y) for x, y in zip(a, b, strict=True)])
    assert res.converged.all()
    assert (res.distance_lower_bound <= np.maximum(ref, 0) + 1e-7).all()
    free = res.distance_lower_bound > FREE_TOL[np.float32]
    assert not (free & (ref <= 0)).any() and free[ref > 2e-5].all()
    np.testing.assert_allclose(res.distance, np.maximum(ref, 0), atol=1e-5)


def test_bad_arguments_raise_naming_them():
    good = cube()
    for bad in (np.zeros((4, 2)), np.zeros((4, 4)), np.zeros((0, 3)), np.zeros(3)):
        with pytest.raises(ValueError, match="points_b must be a"):
            dlgjk_jax.gjk(good, bad)
    with pytest.raises(ValueError, match=r"points_a must be a \(M, n, 3\)"):
        dlgjk_jax.gjk_batch(np.zeros((2, 4, 2)), np.zeros((2, 4, 3)))
    with pytest.raises(ValueError, match="same number of shapes"):
        dlgjk_jax.gjk_batch(np.zeros((2, 4, 3)), np.zeros((3, 4, 3)))
    for tol in (-1.0, float("nan"), float("inf"), np.array([1e-6, 1e-6])):
        with pytest.raises(ValueError, match="tolerance must be"):
            dlgjk_jax.gjk(good, good + 3.0, tolerance=tol)
    for iterations in (0, -3, 2.5):
        with pytest.raises(ValueError, match="iterations must be"):
            dlgjk_jax.gjk(good, good + 3.0, iterations=iterations)


def test_traced_bad_tolerance_is_not_converged():
    a, b = jnp.asarray(cube(), jnp.float32), jnp.asarray(cube((3.0, 0, 0)), jnp.float32)
    with_tol = jax.jit(lambda t: dlgjk_jax.gjk(a, b, tolerance=t))
    for tol in (-1.0, np.nan, np.inf):
        res = with_tol(jnp.float32(tol))
        assert not bool(res.converged) and float(res.distance_lower_bound) == 0.0, tol
    res = with_tol(jnp.float32(1e-6))
    assert bool(res.converged) and abs(float(res.distance_lower_bound) - 2.0) < 1e-5


def overflowing_pairs():
    """float32 cubes whose distance (or tolerance squared) overflows float32."""
    c = cube().astype(np.float32)
    return [
        (c + np.float32(off_a), c + np.float32(off_b))
        for off_a, off_b in (((1e19, 0, 0), (-1e19, 0, 0)), ((3e38, 0, 0), (-3e38, 0, 0)))
    ]


def test_overflow_is_not_certified():
    """Never a NaN bound or a converged result where the arithmetic overflows: the
    lower bound is 0 (>= 0 as documented); shapes together at 1e19 m touch."""
    for a, b in overflowing_pairs():
        res = single(jnp.asarray(a), jnp.asarray(b))
        assert not bool(res.converged) and float(res.distance_lower_bound) == 0.0
    c = cube().astype(np.float32) + np.float32(1e19)
    res = single(jnp.asarray(c), jnp.asarray(c))
    assert float(res.distance_lower_bound) == 0.0 and float(res.distance) == 0.0


@pytest.mark.slow
def test_gjk_batch_overflow_is_not_certified():
    run = jax.jit(gjk_mod.gjk_batch)  # one compile per shape, not op by op
    for a, b in overflowing_pairs():
        res = run(jnp.asarray(a)[None], jnp.asarray(b)[None])
        assert not bool(res.converged[0]) and float(res.distance_lower_bound[0]) == 0.0


def test_posed_hulls_read_in_their_own_frame_match_the_posed_points():
    """`support.Posed` (support points found in the hull's frame, only the chosen vertex
    posed) against the closed form on posed points, in float64: the same support index
    and point, vertices and mean; its coordinate bound is never below the true largest
    coordinate; and the pure-JAX `posed_gjk` on such hulls is judged by coal."""
    from scipy.spatial.transform import Rotation

    from dlgjk_jax._src.geometry import support
    from dlgjk_jax._src.geometry.posed import posed_gjk

    rng = np.random.default_rng(7)
    n = 20
    local = rng.normal(size=(n, 40, 3)) * rng.uniform(0.02, 0.4, (n, 1, 3))
    rot = Rotation.random(n, random_state=7).as_matrix()
    trans = rng.normal(size=(n, 3)) * 0.8
    points = np.einsum("mij,mvj->mvi", rot, local) + trans[:, None]
    others = rng.normal(size=(n, 40, 3)) * 0.1 + rng.normal(size=(n, 1, 3)) * 0.6
    d = rng.normal(size=(n, 3))
    idx = np.array([3, 0, 17, 39])
    cols = np.arange(n, dtype=np.int32)
    table = np.concatenate([local, others])

    @jax.jit
    def evaluate(local, rot, trans, d, table, eye):
        hulls = jax.vmap(support.posed)(local, rot, trans)
        j, p = jax.vmap(support.support)(hulls, d)
        got = jax.vmap(support.vertices, (0, None))(hulls, jnp.asarray(idx))
        parts = (j, p, got, jax.vmap(support.mean)(hulls), jax.vmap(support.scale)(hulls))
        res = posed_gjk(table, cols, rot, trans, cols + n, eye, jnp.zeros_like(trans),
                        backend="jax")  # fmt: skip
        return parts, res

    with jax.enable_x64():
        eye = np.repeat(np.eye(3)[None], n, 0)
        parts, res = jax.tree.map(np.asarray, evaluate(local, rot, trans, d, table, eye))
    j, p, got, mean, bound = parts
    assert np.array_equal(j, np.argmax(np.einsum("mvi,mi->mv", points, d), 1))
    np.testing.assert_allclose(p, points[np.arange(n), j], atol=1e-12)
    np.testing.assert_allclose(got, points[:, idx], atol=1e-12)
    np.testing.assert_allclose(mean, points.mean(1))
    assert np.all(bound >= np.max(np.abs(points), (1, 2)) - 1e-12)
    for m in range(n):
        want = max(coal_distance(points[m], others[m]), 0.0)
        assert abs(float(res.distance[m]) - want) < 1e-9 + 1e-9 * want, m
        assert float(res.lower_bound[m]) <= want + 1e-12, m
