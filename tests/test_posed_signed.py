"""posed_signed_distance: the native CPU kernel (GJK, then EPA inside) against the
pure-JAX reference on the same queries, both against coal's float64 signed distance
(its EPA, tolerances tightened), gradients against central finite differences, and
the rules for skipped, invalid and non-finite queries.

The two backends round differently (the native one as the Python text is written, XLA
with fused multiply-adds), so EPA may grow different polytopes from the same seed;
each stops with its bracket closed within the tolerance, so their depths agree within
twice the bracket, and both agree with coal within it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.geometry.posed_signed import posed_signed_distance

from .helpers import DEGENERATE, SANITIZED, hull_queries, needs_native, rotation

coal = pytest.importorskip("coal")
from dlgjk_jax.judges import coal_hull  # noqa: E402

SANITIZED_DTYPES = [pytest.param(np.float32, marks=pytest.mark.sanitize), np.float64]
TOL_M = {np.float32: 2e-5, np.float64: 1e-9}
"""GJK's and EPA's tolerance (64 eps max(1, |coordinate|), coordinates up to ~50 m) with
room for the rounding of posing the hulls."""
QUERIES = 600
"""Every call of this module runs this many queries (one compiled program per backend
and dtype)."""


def _tol(dtype, ops):
    """(M,) metres: each query's tolerance, `TOL_M` scaled by its coordinates' size."""
    scale = np.maximum(np.abs(ops[3]).max(1), np.abs(ops[6]).max(1))
    return TOL_M[dtype] * np.maximum(1.0, scale)


_jitted = {}


def run(backend, *ops, need=None):
    """`posed_signed_distance(*ops, need, backend=backend)`, jitted, as NumPy arrays."""
    if backend not in _jitted:
        _jitted[backend] = jax.jit(lambda *a: posed_signed_distance(*a, backend=backend))
    need = np.ones(len(ops[1]), bool) if need is None else need
    return jax.tree.map(np.asarray, _jitted[backend](*ops, need))


def assert_faces_give_the_values(ops, res, tol):
    """Each query's face (ia, ib, lam), posed in NumPy, gives its value's magnitude: the
    face the gradient is recomputed from (`posed.differentiable`)."""
    table, col_a, rot_a, trans_a, col_b, rot_b, trans_b = (np.float64(x) for x in ops)
    col_a, col_b = col_a.astype(int), col_b.astype(int)
    on_a = np.einsum("mij,mvj->mvi", rot_a, table[col_a[:, None], res.ia]) + trans_a[:, None]
    on_b = np.einsum("mij,mvj->mvi", rot_b, table[col_b[:, None], res.ib]) + trans_b[:, None]
    gap = np.einsum("mv,mvi->mi", res.lam, on_a) - np.einsum("mv,mvi->mi", res.lam, on_b)
    size = np.linalg.norm(gap, axis=1)
    value = np.abs(res.signed_distance)
    ok = np.isfinite(value) & (value > 0)
    assert ok.sum() > 0.9 * len(value)
    np.testing.assert_array_less(np.abs(size - value)[ok], (tol + 1e-6 * value)[ok])


def coal_signed(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b):
    """(M,) coal's float64 signed distances (negative inside: its EPA's depth) of the
    posed colliders, with GJK's and EPA's tolerances tightened to 1e-10 m."""
    hulls = {}
    out = []
    for m in range(len(col_a)):
        for c in (col_a[m], col_b[m]):
            if c not in hulls:
                hulls[c] = coal_hull(np.asarray(table[c], np.float64))
        ta = coal.Transform3s(np.float64(rot_a[m]), np.float64(trans_a[m]))
        tb = coal.Transform3s(np.float64(rot_b[m]), np.float64(trans_b[m]))
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        req.gjk_tolerance, req.epa_tolerance, req.epa_max_iterations = 1e-10, 1e-10, 1000
        out.append(coal.distance(hulls[col_a[m]], ta, hulls[col_b[m]], tb, req, res))
    return np.array(out)


@needs_native
@pytest.mark.parametrize("dtype", SANITIZED_DTYPES)
def test_backends_agree_and_match_coal(dtype):
    ops = hull_queries(dtype, seed=21, m=QUERIES)
    native = run("native", *ops)
    tol = _tol(dtype, ops)
    solid = (ops[1] < DEGENERATE) & (ops[4] < DEGENERATE)  # qhull cannot hull the others
    judge = coal_signed(*(x[solid] if x.shape[0] == QUERIES else x for x in ops))
    results = {"native": native} if SANITIZED else {"native": native, "jax": run("jax", *ops)}
    for name, res in results.items():
        sd, done = res.signed_distance[solid], res.converged[solid]
        assert not ((sd > 0) & (judge <= 0)).any(), f"{name}: a positive value inside"
        inside = done & (judge < -tol[solid])
        assert inside.sum() > 60, name
        err = np.abs(sd - judge)[done]
        assert (err <= (tol[solid] + 1e-6 * np.abs(judge))[done]).all(), (name, err.max())
        assert done.mean() > 0.95, name
        assert np.isfinite(res.signed_distance).all(), name
        assert_faces_give_the_values(ops, res, tol)
    if not SANITIZED:
        ref = results["jax"]
        both = native.converged & ref.converged
        gap = np.abs(native.signed_distance - ref.signed_distance)[both]
        assert (gap <= 2 * tol[both] + 2e-6 * np.abs(ref.signed_distance[both])).all()
        apart = ref.lower_bound > tol  # GJK certified both ways: the sign is the same
        np.testing.assert_array_equal(native.signed_distance[apart] > 0, True)


@needs_native
def test_an_unconverged_clearance_is_never_more_than_coals():
    """GJK stopped at 4 iterations on 64-vertex spheres 5 cm apart (float32; the rule
    is the same code in float64): where it did not converge the value is its certified
    lower bound, so no value exceeds coal's float64 distance (GJK's distance, an upper
    bound, exceeds it by up to 5.9 mm there)."""
    dtype = np.float32
    rng = np.random.default_rng(25)
    points = rng.normal(size=(2, 64, 3))
    table = (0.1 * points / np.linalg.norm(points, axis=-1, keepdims=True)).astype(dtype)
    m = 200
    direction = rng.normal(size=(m, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    rot = np.stack([rotation(rng) for _ in range(2 * m)]).astype(dtype)
    ops = (table, np.zeros(m, np.int32), rot[:m], np.zeros((m, 3), dtype),
           np.ones(m, np.int32), rot[m:], (0.25 * direction).astype(dtype))  # fmt: skip
    judge = coal_signed(*ops)
    tol = TOL_M[dtype]
    backends = ("native",) if SANITIZED else ("native", "jax")
    for backend in backends:
        kernel = jax.jit(lambda *a, b=backend: posed_signed_distance(*a, iterations=4, backend=b))
        res = jax.tree.map(np.asarray, kernel(*ops))
        assert (~res.converged).sum() > m // 4, backend  # the case is exercised
        assert (res.signed_distance > 0).all(), backend  # apart, and certified so
        over = res.signed_distance - judge
        assert over.max() <= tol, (backend, over.max())
        np.testing.assert_array_equal(res.signed_distance[~res.converged],
                                      res.lower_bound[~res.converged])  # fmt: skip


def test_an_iteration_bound_beyond_the_largest_is_refused():
    ops = hull_queries(np.float32, seed=26, m=8)
    with pytest.raises(ValueError, match="iterations must be <= 65536"):
        posed_signed_distance(*ops, epa_iterations=10**18)


@needs_native
@pytest.mark.parametrize("dtype", SANITIZED_DTYPES)
def test_skipped_invalid_and_non_finite_queries(dtype):
    ops = list(hull_queries(dtype, seed=22, m=QUERIES))
    need = np.ones(QUERIES, bool)
    need[:3] = False
    ops[3] = ops[3].copy()
    ops[3][3] = np.nan  # a NaN translation
    backends = ("native",) if SANITIZED else ("native", "jax")
    for backend in backends:
        res = run(backend, *ops, need=need)
        assert (res.signed_distance[:3] == np.inf).all() and res.converged[:3].all(), backend
        assert (res.lam[:3] == 0).all() and (res.ia[:3] == 0).all(), backend
        assert np.isnan(res.signed_distance[3]) and not res.converged[3], backend
        assert res.lower_bound[3] == 0, backend

    def traced(col_a):
        return posed_signed_distance(ops[0], col_a, *ops[2:], backend="native")

    bad = ops[1].copy()
    bad[5] = 99  # out of range, traced: not refused, but never a number
    res = jax.jit(traced)(bad)
    assert np.isnan(res.signed_distance[5]) and not res.converged[5]


@needs_native
def test_gradients_match_central_differences():
    dtype = np.float64
    table, ca, ra, ta, cb, rb, tb = hull_queries(dtype, seed=23, m=QUERIES)
    ref = run("native", table, ca, ra, ta, cb, rb, tb)
    # smooth where the value is well away from 0 and the queries are solid clouds
    keep = (np.abs(ref.signed_distance) > 1e-3) & ref.converged & (ca < 3) & (cb < 3)
    keep &= np.arange(QUERIES) < 200
    h = 1e-6
    # the native kernel's; the pure-JAX kernel's is the same recomputation
    # (`posed.differentiable`) from its own faces, which `assert_faces_give_the_values`
    # checks

    def total(tb):
        res = posed_signed_distance(table, ca, ra, ta, cb, rb, tb, jnp.asarray(keep),
                                    backend="native")  # fmt: skip
        return jnp.sum(jnp.where(keep, res.signed_distance, 0.0))

    f, grad = jax.jit(total), jax.jit(jax.grad(total))(tb)
    rng = np.random.default_rng(7)
    rows = rng.choice(np.nonzero(keep)[0], 12, replace=False)
    inside = 0
    for m in rows:
        inside += ref.signed_distance[m] < 0
        for k in range(3):
            plus, minus = tb.copy(), tb.copy()
            plus[m, k] += h
            minus[m, k] -= h
            fd = (float(f(plus)) - float(f(minus))) / (2 * h)
            assert abs(float(grad[m, k]) - fd) <= 1e-5 * max(1.0, abs(fd)), (m, k)
    assert inside >= 3, "too few overlapping queries checked"


@needs_native
def test_robot_signed_distances_run_the_native_kernel():
    # their values are judged by coal in test_signed_distance.py
    robot = dlgjk_jax.load_robot("four_arm")
    rng = np.random.default_rng(24)
    lower, upper = robot.sample_range
    q = jnp.asarray(rng.uniform(lower, upper, (64, robot.n_joints)), jnp.float32)
    res = dlgjk_jax.signed_distances(robot, q)
    lowered = jax.jit(lambda x: dlgjk_jax.signed_distances(robot, x)).lower(q).as_text()
    assert "dlgjk_posed_signed_f32" in lowered  # the native kernel, not the pure-JAX one
    grad = jax.grad(lambda x: jnp.sum(dlgjk_jax.signed_distances(robot, x).arm_pairs))(q)
    assert np.isfinite(np.asarray(grad)).all()
    assert np.asarray(res.collider_pairs).min() < 0 < np.asarray(res.collider_pairs).max()
