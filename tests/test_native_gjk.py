"""posed_gjk: the native CPU kernel against the pure-JAX reference (the same states, in
one process), both against coal's float64 distances, and gradients against finite
differences.

The native kernel rounds as gjk_distance.py is written, XLA's compiled reference with
fused multiply-adds, so the two agree to rounding: where a support direction ties two
vertices (parallel faces) they may take different paths, and stop at different points
within GJK's documented gap. Verdicts and convergence must be identical.
"""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking.colliders import (
    collider_poses,
    collider_tables,
    pair_bounds,
    pair_tables,
    used_colliders,
)
from dlgjk_jax._src.checking.exact import certified_free, free_tolerance
from dlgjk_jax._src.geometry import gjk_distance, native_library
from dlgjk_jax._src.geometry import pair_bounds as bounds_mod
from dlgjk_jax._src.geometry.posed import posed_gjk
from dlgjk_jax.judges import coal_distance, coal_hull

from .helpers import BACKENDS, DEGENERATE, SANITIZED, hull_queries, needs_native

coal = pytest.importorskip("coal")

DTYPES = [np.float32, np.float64]
SANITIZED_DTYPES = [pytest.param(np.float32, marks=pytest.mark.sanitize), np.float64]
ATOL_M = {np.float32: 1e-5, np.float64: 1e-11}  # default tolerance 64 eps on metre shapes
COAL_SLACK = 16  # x eps x max(1 m, |coordinates|): the rounding of the posing and of <u, w>


def rel_gap(dtype):
    """GJK's relative gap criterion (RELATIVE_GAP_EPS eps): each backend's distance is
    within it (plus the tolerance) of the true one, so of the other's within twice it."""
    return 2 * gjk_distance.RELATIVE_GAP_EPS * np.finfo(dtype).eps


REFERENCE_SIZES = (1024, 16384)
"""The query counts the pure-JAX reference runs at (`_padded`)."""


def run(backend, *args, **kwargs):
    """`posed_gjk(*args, backend=backend, **kwargs)` as NumPy arrays, jitted once per
    backend and options; the pure-JAX reference on its queries padded to the least of
    `REFERENCE_SIZES` that holds them (`_padded`), so that its programs (1 to 3 s of
    compilation each) are compiled once for all of a module's query counts."""
    m = len(args[1])
    if backend == "jax":
        args = _padded(args, next((n for n in REFERENCE_SIZES if n >= m), m))
    out = _jitted(backend, tuple(sorted(kwargs.items())))(*args)
    return jax.tree.map(lambda x: np.asarray(x)[:m], out)


def _padded(args, size):
    """`posed_gjk`'s positional operands (table, col_a, rot_a, trans_a, col_b, rot_b,
    trans_b[, need[, pose_a[, pose_b]]]) with `size` queries: each per-query operand
    (the colliders, the poses where no pose index is given, need, the pose indices)
    gets copies of its first query, which need marks as not run; need is all True where
    none was given (the same queries run)."""
    args = list(args) + [None] * (10 - len(args))
    m = len(args[1])
    if args[7] is None:
        args[7] = np.ones(m, bool)
    per_query = [1, 4, 7, 8, 9] + [2, 3] * (args[8] is None) + [5, 6] * (args[9] is None)
    for i in per_query:
        if args[i] is not None:
            x = np.asarray(args[i])
            fill = np.zeros_like(x[:1]) if i == 7 else x[:1]
            args[i] = np.concatenate([x, np.repeat(fill, size - m, 0)])
    while args[-1] is None:
        args.pop()
    return args


_cache = {}


def _jitted(backend, options):
    key = (backend, options)
    if key not in _cache:
        _cache[key] = jax.jit(lambda *a: posed_gjk(*a, backend=backend, **dict(options)))
    return _cache[key]


@jax.jit(static_argnums=0)
def states_poses(robot, q):
    """(rot (n, C, 3, 3), trans (n, C, 3)) of every collider at each of the (n, n_joints)
    states q: one compiled kernel per robot and shape (vmapped outside jit, each of
    forward kinematics' operations would compile on its own)."""
    return jax.vmap(lambda x: collider_poses(robot, x))(q)


def robot_queries(dtype, n_states, seed):
    """(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b): every collider pair of
    four_arm's arm pairs at n_states random states (the queries of exact_check)."""
    robot = dlgjk_jax.load_robot("four_arm")
    rng = np.random.default_rng(seed)
    lower, upper = robot.sample_range
    q = rng.uniform(lower, upper, (n_states, robot.n_joints)).astype(dtype)
    rot, trans = states_poses(robot, jnp.asarray(q))
    rot, trans = np.asarray(rot), np.asarray(trans)
    col_a, col_b, _, _ = pair_tables(robot, robot.pairs)
    used = np.asarray(used_colliders(robot, robot.pairs))
    col_a, col_b = used[col_a], used[col_b]
    k = len(col_a)
    s, p = np.repeat(np.arange(n_states), k), np.tile(np.arange(k), n_states)
    ca, cb = col_a[p].astype(np.int32), col_b[p].astype(np.int32)
    table = collider_tables(robot)["points"].astype(dtype)
    return table, ca, rot[s, ca], trans[s, ca], cb, rot[s, cb], trans[s, cb]


def coal_distances(table, col_a, rot_a, trans_a, col_b, rot_b, trans_b):
    """(M,) coal's float64 distances (< 0: overlap depth) of the same posed colliders."""
    hulls = {}

    def hull(c):
        if c not in hulls:
            hulls[c] = coal_hull(np.asarray(table[c], np.float64))
        return hulls[c]

    out = []
    for m in range(len(col_a)):
        ta = coal.Transform3s(np.float64(rot_a[m]), np.float64(trans_a[m]))
        tb = coal.Transform3s(np.float64(rot_b[m]), np.float64(trans_b[m]))
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        out.append(coal.distance(hull(col_a[m]), ta, hull(col_b[m]), tb, req, res))
    return np.array(out)


def assert_agree(native, ref, dtype, need):
    """The two backends' results: identical verdicts and flags, distances within GJK's
    documented gap, the skipped queries' fixed results."""
    np.testing.assert_array_equal(
        certified_free(native.converged, native.lower_bound, dtype),
        certified_free(ref.converged, ref.lower_bound, dtype),
    )
    np.testing.assert_array_equal(native.converged, ref.converged)
    finite = np.isfinite(ref.distance)
    np.testing.assert_array_equal(finite, np.isfinite(native.distance))
    d_ref, d_nat = ref.distance[finite], native.distance[finite]
    assert (np.abs(d_nat - d_ref) <= ATOL_M[dtype] + rel_gap(dtype) * d_ref).all()
    done = finite & ref.converged  # a bound that stopped short may be anywhere below
    lb_ref, lb_nat = ref.lower_bound[done], native.lower_bound[done]
    assert (np.abs(lb_nat - lb_ref) <= ATOL_M[dtype] + rel_gap(dtype) * ref.distance[done]).all()
    skipped = ~np.asarray(need)
    for res in (native, ref):
        assert (res.distance[skipped] == np.inf).all()
        assert (res.lower_bound[skipped] == np.inf).all()
        assert res.converged[skipped].all() and (res.iterations[skipped] == 0).all()
        assert (res.lam[skipped] == 0).all() and (res.ia[skipped] == 0).all()


def assert_below_coal(res, ref, dtype, trans):
    """The certified lower bound never exceeds coal's float64 distance (but for the
    rounding of posing and products in `dtype`, relative to the (M,) coordinates'
    magnitude `trans`); "free" never overlaps."""
    ok = np.isfinite(res.distance)
    slack = COAL_SLACK * np.finfo(dtype).eps * np.maximum(1.0, trans)
    assert (res.lower_bound[ok] <= (np.maximum(ref, 0) + slack)[ok]).all()
    free = certified_free(res.converged, res.lower_bound, dtype)
    assert not (free & (ref <= 0)).any(), "a false 'free' verdict"


@needs_native
@pytest.mark.parametrize("dtype", SANITIZED_DTYPES)
def test_robot_pairs_match_reference_and_coal(dtype):
    ops = robot_queries(dtype, n_states=200, seed=0)
    need = np.random.default_rng(1).uniform(size=len(ops[1])) < 0.9
    native = run("native", *ops, need)
    ref = None if SANITIZED else run("jax", *ops, need)
    if ref is not None:
        assert_agree(native, ref, dtype, need)
    dist = coal_distances(*ops)
    scale = np.maximum(np.abs(ops[3]).max(1), np.abs(ops[6]).max(1))
    for res in (native,) if ref is None else (native, ref):
        assert_below_coal(res, np.where(need, dist, np.inf), dtype, scale)
    assert (dist[need] <= 0).sum() > 10 and (dist[need] > 0).sum() > 1000  # both verdicts
    assert (native.iterations[need] >= 1).all() and native.converged.all()


@needs_native
@pytest.mark.parametrize("dtype", SANITIZED_DTYPES)
def test_random_and_degenerate_hulls(dtype):
    ops = hull_queries(dtype, seed=2)
    need = np.ones(len(ops[1]), bool)
    native = run("native", *ops, need)
    ref = None if SANITIZED else run("jax", *ops, need)
    if ref is not None:
        assert_agree(native, ref, dtype, need)
    # qhull (inside coal) cannot hull the point and the flat polygon: coal judges the rest
    solid = (ops[1] < DEGENERATE) & (ops[4] < DEGENERATE)
    dist = coal_distances(*(x[solid] if x.shape[0] == len(solid) else x for x in ops))
    scale = np.maximum(np.abs(ops[3]).max(1), np.abs(ops[6]).max(1))[solid]
    for res in (native,) if ref is None else (native, ref):
        assert_below_coal(jax.tree.map(lambda x: x[solid], res), dist, dtype, scale)
    free = certified_free(native.converged, native.lower_bound, dtype)
    assert free.sum() > 200 and (~free).sum() > 100


@needs_native
@pytest.mark.parametrize("dtype", SANITIZED_DTYPES)
def test_non_finite_input_and_bad_traced_index(dtype):
    table, ca, ra, ta, cb, rb, tb = (np.array(x) for x in hull_queries(dtype, seed=3, m=8))
    table[1, 3, 0] = np.nan  # a vertex of collider 1, never a support point perhaps
    ca[:2] = 1
    ra[2, 0, 1] = np.inf
    tb[3, 2] = np.nan
    ca[4], cb[5] = 7, -1  # out of range: only reachable traced
    ca[6:] = cb[6:] = 0
    need = np.ones(8, bool)
    with pytest.raises(ValueError, match="col_a"):
        posed_gjk(table, ca, ra, ta, cb, rb, tb, need)
    for backend in BACKENDS:
        res = run(backend, table, ca, ra, ta, cb, rb, tb, need)
        bad = slice(0, 6)
        assert np.isnan(res.distance[bad]).all(), backend
        assert (res.lower_bound[bad] == 0).all() and not res.converged[bad].any(), backend
        assert np.isfinite(res.distance[6:]).all() and res.converged[6:].all(), backend


@needs_native
def test_gradients_match_finite_differences():
    dtype = np.float64
    table, ca, ra, ta, cb, rb, tb = hull_queries(dtype, seed=4, m=60)
    ref = run("jax", table, ca, ra, ta, cb, rb, tb)
    keep = (ref.distance > 1e-3) & ref.converged  # the distance is smooth there
    ops = [x[keep] if x.ndim and x.shape[0] == len(keep) else x for x in (ca, ra, ta, cb, rb, tb)]
    ca, ra, ta, cb, rb, tb = ops
    h = 1e-6
    grads = {}
    for backend in ("native", "jax"):

        def total(table, ra, tb, backend=backend):
            res = posed_gjk(table, ca, ra, ta, cb, rb, tb, backend=backend)
            return jnp.sum(res.distance)

        f = jax.jit(total)
        grads[backend] = [np.asarray(g) for g in jax.jit(jax.grad(total, (0, 1, 2)))(table, ra, tb)]
        # the table: vertices of final faces of the random clouds (0-2, in general
        # position; a flat polygon's distance has one-sided derivatives in z)
        face_m, face_j = np.nonzero(ref.lam[keep] > 0.1)
        rows = [(ca[m], ref.ia[keep][m, j]) for m, j in zip(face_m, face_j, strict=True)]
        table_idx = [(c, v, k) for c, v in rows if c < 3 for k in range(3)][:9]
        for arg, g in zip((0, 1, 2), grads[backend], strict=True):
            base = [table, ra, tb]
            x = base[arg]
            rng = np.random.default_rng(arg)
            picks = [tuple(rng.integers(0, s) for s in x.shape) for _ in range(6)]
            for idx in table_idx + picks[:3] if arg == 0 else picks:
                plus, minus = x.copy(), x.copy()
                plus[idx] += h
                minus[idx] -= h
                args_p, args_m = list(base), list(base)
                args_p[arg], args_m[arg] = plus, minus
                fd = (float(f(*args_p)) - float(f(*args_m))) / (2 * h)
                assert abs(g[idx] - fd) <= 1e-6 * max(1.0, abs(fd)), (backend, arg, idx)
    for g_native, g_ref in zip(grads["native"], grads["jax"], strict=True):
        np.testing.assert_allclose(g_native, g_ref, atol=1e-6)
    assert keep.sum() >= 20


@needs_native
@pytest.mark.parametrize("batch", [(), (1,), (3, 2)])
def test_vmap_matches_flat_batch(batch):
    dtype = np.float32
    n = int(np.prod(batch, dtype=int))
    table, ca, ra, ta, cb, rb, tb = robot_queries(dtype, n_states=n, seed=5)
    k = len(ca) // n
    shaped = [x.reshape(batch + (k,) + x.shape[1:]) for x in (ca, ra, ta, cb, rb, tb)]
    flat = run("native", table, ca, ra, ta, cb, rb, tb)
    fn = lambda ca, ra, ta, cb, rb, tb: posed_gjk(table, ca, ra, ta, cb, rb, tb)  # noqa: E731
    for _ in batch:
        fn = jax.vmap(fn)
    out = jax.tree.map(np.asarray, jax.jit(fn)(*shaped))
    for name in flat._fields:
        got = getattr(out, name).reshape(getattr(flat, name).shape)
        np.testing.assert_array_equal(got, getattr(flat, name), err_msg=name)


@needs_native
def test_vmap_over_tables_and_shared_poses():
    dtype = np.float64
    table, ca, ra, ta, cb, rb, tb = hull_queries(dtype, seed=6, m=40)
    tables = np.stack([table, table * 1.5, table[::-1].copy()])
    fn = jax.jit(jax.vmap(lambda t: posed_gjk(t, ca, ra, ta, cb, rb, tb, backend="native")))
    out = jax.tree.map(np.asarray, fn(tables))
    for i, t in enumerate(tables):
        one = run("native", t, ca, ra, ta, cb, rb, tb)
        np.testing.assert_array_equal(out.distance[i], one.distance)
        np.testing.assert_array_equal(out.ia[i], one.ia)
        ref = run("jax", t, ca, ra, ta, cb, rb, tb)
        assert_agree(one, ref, dtype, np.ones(len(ca), bool))


@needs_native
def test_default_backend_is_native_on_cpu():
    ops = hull_queries(np.float32, seed=7, m=50)
    default, native = run(None, *ops), run("native", *ops)
    for name in native._fields:
        np.testing.assert_array_equal(getattr(default, name), getattr(native, name))


@needs_native
@pytest.mark.sanitize
def test_thread_count_does_not_change_results(monkeypatch):
    ops = robot_queries(np.float32, n_states=40, seed=8)  # 1080 queries: up to 16 threads
    outs = []
    for threads in ("1", "3", "16"):
        monkeypatch.setenv("DLGJK_THREADS", threads)
        outs.append(run("native", *ops))
    for other in outs[1:]:
        for name in other._fields:
            np.testing.assert_array_equal(getattr(other, name), getattr(outs[0], name))


@needs_native
@pytest.mark.parametrize("dtype", DTYPES)
def test_check_mode_verdicts(dtype):
    ops = robot_queries(dtype, n_states=100, seed=9)
    ft = free_tolerance(dtype)
    checks = {}
    for backend in ("native", "jax"):
        full, check = run(backend, *ops), run(backend, *ops, free_tolerance=ft)
        np.testing.assert_array_equal(
            certified_free(check.converged, check.lower_bound, dtype),
            certified_free(full.converged, full.lower_bound, dtype),
        )
        assert (check.iterations <= full.iterations).all()
        slack = ATOL_M[dtype] + rel_gap(dtype) * full.distance
        assert (check.distance >= full.distance - slack).all()
        assert (check.iterations < full.iterations).mean() > 0.2
        checks[backend] = check
    np.testing.assert_array_equal(
        certified_free(checks["native"].converged, checks["native"].lower_bound, dtype),
        certified_free(checks["jax"].converged, checks["jax"].lower_bound, dtype),
    )


@pytest.mark.sanitize
def test_malformed_inputs_raise():
    table, ca, ra, ta, cb, rb, tb = hull_queries(np.float32, seed=11, m=5)
    good = dict(table=table, col_a=ca, rot_a=ra, trans_a=ta, col_b=cb, rot_b=rb, trans_b=tb)
    bad = {
        "table": [table[..., :2], table[0], table.astype(np.float16), np.zeros((0, 4, 3))],
        "col_a": [ca[:, None], ca.astype(np.float32), ca[:4]],
        "rot_a": [ra[:, :2], ra[:4]],
        "trans_a": [ta[:, :2], ta[None]],
        "col_b": [cb + 100],
        "rot_b": [rb.reshape(5, 9)],
        "trans_b": [tb.astype(np.complex64)],
        "need": [np.ones(5, np.int32), np.ones(4, bool)],
    }
    for name, values in bad.items():
        for value in values:
            args = dict(good, **{name: value})
            need = args.pop("need", np.ones(5, bool))
            with pytest.raises(ValueError, match=name):
                posed_gjk(*args.values(), need)
    for options, match in (
        ({"iterations": 0}, "iterations"),
        ({"free_tolerance": -1.0}, "free_tolerance"),
        ({"backend": "gpu"}, "backend"),
    ):
        with pytest.raises(ValueError, match=match):
            posed_gjk(*good.values(), **options)


@needs_native
def test_native_status_line():
    assert native_library.native_available() and native_library.native_unavailable_reason() is None


FALLBACK = """
import numpy as np
from dlgjk_jax._src.geometry import native_library as lib, posed as m
table = np.zeros((1, 2, 3), np.float32)
col, rot = np.zeros(1, np.int32), np.eye(3, dtype=np.float32)[None]
res = m.posed_gjk(table, col, rot, np.zeros((1, 3), np.float32), col, rot,
                  np.ones((1, 3), np.float32))
print(lib.native_available(), float(res.distance[0]), lib.native_unavailable_reason())
try:
    m.posed_gjk(table, col, rot, np.zeros((1, 3), np.float32), col, rot,
                np.ones((1, 3), np.float32), backend="native")
except ValueError as err:
    print("refused:", err)
"""


def test_pure_jax_fallback_when_native_is_off():
    env = dict(os.environ, DLGJK_NATIVE="0")
    out = subprocess.run(
        [sys.executable, "-c", FALLBACK], env=env, capture_output=True, text=True, check=True
    ).stdout.splitlines()
    available, distance, reason = out[0].split(" ", 2)
    assert available == "False" and float(distance) == pytest.approx(np.sqrt(3.0))
    assert "DLGJK_NATIVE=0" in reason and "pure-JAX" in reason
    assert out[1].startswith("refused: backend='native'")


def robot_pose_tables(dtype, n_states, seed):
    """(table, col_a, rot, trans, col_b, pose_a, pose_b): `robot_queries`' queries with
    the poses as one (n_states * C,) table of every collider's pose at every state,
    indexed by state * C + collider."""
    robot = dlgjk_jax.load_robot("four_arm")
    rng = np.random.default_rng(seed)
    lower, upper = robot.sample_range
    q = rng.uniform(lower, upper, (n_states, robot.n_joints)).astype(dtype)
    rot, trans = states_poses(robot, jnp.asarray(q))
    n_col = rot.shape[1]
    rot, trans = np.asarray(rot).reshape(-1, 3, 3), np.asarray(trans).reshape(-1, 3)
    col_a, col_b, _, _ = pair_tables(robot, robot.pairs)
    used = np.asarray(used_colliders(robot, robot.pairs))
    col_a, col_b = used[col_a], used[col_b]
    k = len(col_a)
    s, p = np.repeat(np.arange(n_states), k), np.tile(np.arange(k), n_states)
    ca, cb = col_a[p].astype(np.int32), col_b[p].astype(np.int32)
    pa, pb = (s * n_col + ca).astype(np.int32), (s * n_col + cb).astype(np.int32)
    table = collider_tables(robot)["points"].astype(dtype)
    return table, ca, rot, trans, cb, pa, pb


@needs_native
@pytest.mark.parametrize("dtype", DTYPES)
def test_pose_indices_match_the_gathered_form(dtype):
    table, ca, rot, trans, cb, pa, pb = robot_pose_tables(dtype, n_states=60, seed=12)
    need = np.random.default_rng(13).uniform(size=len(ca)) < 0.8
    gathered = (table, ca, rot[pa], trans[pa], cb, rot[pb], trans[pb], need)
    indexed = (table, ca, rot, trans, cb, rot, trans, need, pa, pb)
    for backend in ("native", "jax"):
        a, b = run(backend, *gathered), run(backend, *indexed)
        for name in a._fields:
            np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert_agree(run("native", *indexed), run("jax", *indexed), dtype, need)
    # only one side indexed; the other one pose per query
    one_side = run("native", table, ca, rot, trans, cb, rot[pb], trans[pb], need, pa)
    np.testing.assert_array_equal(one_side.distance, run("native", *gathered).distance)


@needs_native
@pytest.mark.parametrize("dtype", DTYPES)
def test_pose_index_out_of_range(dtype):
    table, ca, rot, trans, cb, pa, pb = robot_pose_tables(dtype, n_states=2, seed=14)
    n_poses = len(rot)
    pa, pb = pa.copy(), pb.copy()
    pa[3], pb[5], pa[7] = n_poses, -1, n_poses + 100
    with pytest.raises(ValueError, match="pose_a holds pose index"):
        posed_gjk(table, ca, rot, trans, cb, rot, trans, None, pa, np.zeros_like(pb))
    with pytest.raises(ValueError, match="pose_b holds pose index -1"):
        posed_gjk(table, ca, rot, trans, cb, rot, trans, None, np.zeros_like(pa), pb)
    with pytest.raises(ValueError, match="rot_a"):
        posed_gjk(table, ca, rot[:, :2], trans, cb, rot, trans, None, pa % 3, pb % 3)
    with pytest.raises(ValueError, match="trans_b"):
        posed_gjk(table, ca, rot, trans, cb, rot, trans[:-1], None, pa % 3, pb % 3)
    with pytest.raises(ValueError, match="pose_a"):
        posed_gjk(table, ca, rot, trans, cb, rot, trans, None, pa[:-1] % 3, pb % 3)
    with pytest.raises(ValueError, match="pose_b"):
        posed_gjk(table, ca, rot, trans, cb, rot, trans, None, pa % 3, (pb % 3) * 1.0)
    need = np.ones(len(ca), bool)
    bad = np.zeros(len(ca), bool)
    bad[[3, 5, 7]] = True
    for backend in ("native", "jax"):
        res = run(backend, table, ca, rot, trans, cb, rot, trans, need, pa, pb)
        assert np.isnan(res.distance[bad]).all(), backend
        assert (res.lower_bound[bad] == 0).all() and not res.converged[bad].any(), backend
        assert (res.iterations[bad] == 0).all() and (res.lam[bad] == 0).all(), backend
        assert np.isfinite(res.distance[~bad]).all(), backend
    # an empty pose table: every query uncertain
    for backend in ("native", "jax"):
        res = run(backend, table, ca[:4], rot[:0], trans[:0], cb[:4], rot, trans,
                  need[:4], pa[:4] % 2, pb[:4])  # fmt: skip
        assert np.isnan(res.distance).all() and not res.converged.any(), backend


@needs_native
@pytest.mark.sanitize
def test_pose_indices_under_vmap():
    dtype = np.float32
    batch = 3
    parts = [robot_pose_tables(dtype, n_states=4, seed=15 + i) for i in range(batch)]
    table, ca, _, _, cb, pa, pb = parts[0]
    rots = np.stack([p[2] for p in parts])
    transes = np.stack([p[3] for p in parts])
    perm = np.random.default_rng(16).permutation(len(pa)).astype(np.int32)
    pas = np.stack([pa, pa[perm], pa])
    for shared_index in (False, True):

        def fn(r, t, a, b=pb):
            return posed_gjk(table, ca, r, t, cb, r, t, None, a, b, backend="native")

        if shared_index:
            out = jax.jit(jax.vmap(lambda r, t: fn(r, t, pa)))(rots, transes)
        else:
            out = jax.jit(jax.vmap(fn))(rots, transes, pas)
        out = jax.tree.map(np.asarray, out)
        for i in range(batch):
            a = pa if shared_index else pas[i]
            one = run("native", table, ca, rots[i], transes[i], cb, rots[i], transes[i],
                      None, a, pb)  # fmt: skip
            for name in one._fields:
                np.testing.assert_array_equal(getattr(out, name)[i], getattr(one, name))


@needs_native
def test_pose_indices_gradients_match_the_gathered_form():
    dtype = np.float64
    table, ca, rot, trans, cb, pa, pb = robot_pose_tables(dtype, n_states=3, seed=17)

    def indexed(rot, trans, backend):
        res = posed_gjk(table, ca, rot, trans, cb, rot, trans, None, pa, pb, backend=backend)
        return jnp.sum(jnp.where(jnp.isfinite(res.distance), res.distance, 0.0))

    def gathered(rot, trans, backend):
        res = posed_gjk(table, ca, rot[pa], trans[pa], cb, rot[pb], trans[pb], backend=backend)
        return jnp.sum(jnp.where(jnp.isfinite(res.distance), res.distance, 0.0))

    for backend in ("native", "jax"):
        g_i = jax.jit(jax.grad(indexed, (0, 1)), static_argnums=2)(rot, trans, backend)
        g_g = jax.jit(jax.grad(gathered, (0, 1)), static_argnums=2)(rot, trans, backend)
        for a, b in zip(g_i, g_g, strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-9, atol=1e-12)
            assert np.abs(np.asarray(a)).max() > 0


def robot_bounds(robot_name, dtype, n_states, seed):
    """The poses and pair tables of `exact.check_chunk`'s broadphase: (robot, rot
    (n, C, 3, 3), trans (n, C, 3), col_a, col_b (K,) int32 into all the colliders)."""
    robot = dlgjk_jax.load_robot(robot_name)
    lower, upper = robot.sample_range
    q = np.random.default_rng(seed).uniform(lower, upper, (n_states, robot.n_joints))
    rot, trans = states_poses(robot, jnp.asarray(q.astype(dtype)))
    col_a, col_b, _, _ = pair_tables(robot, robot.pairs)
    used = np.asarray(used_colliders(robot, robot.pairs))
    return robot, np.asarray(rot), np.asarray(trans), used[col_a], used[col_b]


def run_bounds(robot, rot, trans, col_a, col_b, backend):
    every = tuple(range(len(robot.colliders)))
    fn = jax.jit(jax.vmap(lambda r, t: pair_bounds(robot, every, r, t, col_a, col_b, backend)))
    return jax.tree.map(np.asarray, fn(rot, trans))


@needs_native
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("robot_name", ["example:baxter", "four_arm"])
def test_native_pair_bounds_match_the_reference_and_are_below_coal(robot_name, dtype):
    robot, rot, trans, col_a, col_b = robot_bounds(robot_name, dtype, n_states=12, seed=18)
    (lo_n, up_n), (lo_r, up_r) = (
        run_bounds(robot, rot, trans, col_a, col_b, b) for b in ("native", "jax")
    )
    # to rounding: a few eps of the scene's scale (the poses' coordinates and radii)
    scale = np.abs(trans).max() + collider_tables(robot)["radius"].max() + 1.0
    tol = 64 * np.finfo(dtype).eps * scale
    assert np.isfinite(lo_n).all() and np.isfinite(up_n).all()
    assert np.abs(lo_n - lo_r).max() <= tol and np.abs(up_n - up_r).max() <= tol
    assert (lo_n < up_n).all()
    # certified: below coal's float64 distance of the hulls at the same (rounded) poses
    points = collider_tables(robot)["points"]
    sizes = [len(c.points) for c in robot.colliders]
    for s in range(len(rot)):
        r64, t64 = rot[s].astype(np.float64), trans[s].astype(np.float64)
        hulls = [coal_hull(points[c, : sizes[c]] @ r64[c].T + t64[c]) for c in range(len(sizes))]
        true = np.array(
            [coal_distance(hulls[a], hulls[b]) for a, b in zip(col_a, col_b, strict=True)]
        )
        assert (lo_n[s] <= np.maximum(true, 0.0)).all(), (s, np.max(lo_n[s] - true))
        assert (lo_r[s] <= np.maximum(true, 0.0)).all()
    assert (lo_n > 0).mean() > 0.3  # and not vacuous


@needs_native
@pytest.mark.sanitize
def test_native_pair_bounds_bad_indices_and_batches():
    robot, rot, trans, col_a, col_b = robot_bounds("four_arm", np.float32, n_states=3, seed=19)
    tables = collider_tables(robot)
    statics = [
        tables[k].astype(np.float32) for k in ("center", "radius", "segment", "capsule_radius")
    ]
    n_col = len(robot.colliders)
    with pytest.raises(ValueError, match="col_b"):
        bounds_mod.pair_bounds(*statics, rot[0], trans[0], col_a, col_b + n_col)
    with pytest.raises(ValueError, match="segment"):
        bounds_mod.pair_bounds(*statics[:2], statics[2][:, :1], statics[3], rot[0], trans[0],
                               col_a, col_b)  # fmt: skip
    bad_a = col_a.copy()
    bad_a[[1, 4]] = [n_col, -3]
    for backend in BACKENDS:
        fn = jax.jit(lambda r, t, a, b=backend: bounds_mod.pair_bounds(
            *statics, r, t, a, col_b, backend=b))  # fmt: skip
        lo, up = (np.asarray(x) for x in fn(rot[0], trans[0], bad_a))
        assert np.isnan(lo[[1, 4]]).all() and np.isnan(up[[1, 4]]).all(), backend
        assert np.isfinite(np.delete(lo, [1, 4])).all(), backend
        # nested vmap (states x a second axis) equals one call per state
        two = jax.jit(jax.vmap(jax.vmap(fn, (0, 0, None)), (None, None, 0)))
        lo2, up2 = (np.asarray(x) for x in two(rot, trans, np.stack([col_a, bad_a])))
        for s in range(len(rot)):
            for i, a in enumerate((col_a, bad_a)):
                ref = [np.asarray(x) for x in fn(rot[s], trans[s], a)]
                np.testing.assert_array_equal(lo2[i, s], ref[0])
                np.testing.assert_array_equal(up2[i, s], ref[1])
