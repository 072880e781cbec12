"""grouped_check, the fused per-state kernel: the native lowering against the pure-JAX
reference (one process, the same states), both against coal's float64 distances of
each arm pair, in distance mode and check mode, with the group mask, bad input and
batching."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking.colliders import collider_poses, collider_tables
from dlgjk_jax._src.checking.exact import chunk_tables, free_tolerance
from dlgjk_jax._src.geometry import grouped, native_library
from dlgjk_jax.judges import coal_pair_distances

from .helpers import BACKENDS

pytest.importorskip("coal")

needs_native = pytest.mark.skipif(
    not native_library.native_available(), reason=str(native_library.native_unavailable_reason())
)
DTYPES = [np.float32, np.float64]
ATOL_M = {np.float32: 2e-5, np.float64: 1e-10}  # GJK tolerance and gap of either kernel
COAL_SLACK_M = {np.float32: 2e-5, np.float64: 1e-9}  # float32 poses vs coal's float64 ones
STATIC = ("points", "center", "radius", "segment", "capsule_radius")


def states(robot, n, seed):
    """(2n, n_joints): n uniform states and n with pairs near contact (the uniform ones
    pulled halfway to the robot's home, where its arms sit close)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(*robot.sample_range, (n, robot.n_joints))
    home = 0.5 * (robot.lower + robot.upper)
    return np.concatenate([q, 0.5 * (q + home)])


def run(robot, q, dtype, backend, check=None, check_only=False):
    """Per-state `GroupedResult` (NumPy) of the robot's arm pairs at states q."""
    n_groups = chunk_tables(robot, robot.pairs)[3].shape[0]
    mask = jnp.ones(n_groups, bool) if check is None else jnp.asarray(check)
    kernel = _kernel(robot, np.dtype(dtype), backend, check_only)
    return jax.tree.map(np.asarray, kernel(jnp.asarray(q, dtype), mask))


@functools.cache
def _kernel(robot, dtype, backend, check_only):
    """The jitted, vmapped `grouped_check` of (states, group mask): one per robot, dtype,
    backend and mode, so a test that runs it again compiles nothing."""
    col_a, col_b, owner, _ = chunk_tables(robot, robot.pairs)
    tables = [jnp.asarray(collider_tables(robot)[k], dtype) for k in STATIC]

    def one(x, mask):
        rot, trans = collider_poses(robot, x)
        return grouped.grouped_check(
            *tables, rot, trans, col_a, col_b, owner, mask, check_only=check_only,
            free_tolerance=free_tolerance(dtype), backend=backend,
        )  # fmt: skip

    return jax.jit(jax.vmap(one, in_axes=(0, None)))


@needs_native
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("robot_name", ["example:baxter", "four_arm"])
def test_native_matches_the_reference_and_coal(robot_name, dtype):
    robot = dlgjk_jax.load_robot(robot_name)
    q = states(robot, 24, seed=3)
    nat, ref = (run(robot, q, dtype, b) for b in ("native", "jax"))
    np.testing.assert_array_equal(nat.collide, ref.collide)
    np.testing.assert_array_equal(nat.converged, ref.converged)
    assert nat.collide.any() and (~nat.collide).any()  # both verdicts are exercised
    free = ~nat.collide
    np.testing.assert_allclose(nat.distance[free], ref.distance[free], atol=ATOL_M[dtype])
    np.testing.assert_allclose(nat.lower_bound[free], ref.lower_bound[free], atol=ATOL_M[dtype])
    truth = np.array([coal_pair_distances(robot, s) for s in q])  # float64 judge
    for res in (nat, ref):
        assert not (~res.collide & (truth <= 0)).any(), "a false 'free'"
        assert (res.lower_bound <= np.maximum(truth, 0) + COAL_SLACK_M[dtype]).all()
        both = ~res.collide
        assert (np.abs(res.distance[both] - truth[both]) <= 1e-4).all()  # the group's minimum


@needs_native
@pytest.mark.parametrize("robot_name", ["example:baxter", "four_arm"])
def test_check_mode_gives_the_state_verdict(robot_name):
    robot = dlgjk_jax.load_robot(robot_name)
    q = states(robot, 24, seed=4)
    full = run(robot, q, np.float32, "native")
    truth = np.array([coal_pair_distances(robot, s) for s in q]).min(1)
    for backend in ("native", "jax"):
        res = run(robot, q, np.float32, backend, check_only=True)
        np.testing.assert_array_equal(res.collide.any(1), full.collide.any(1))
        assert not (~res.collide.any(1) & (truth <= 0)).any(), "a false 'free'"
        assert np.isnan(res.distance).all()
        free = ~res.collide  # a certified group's bound is a bound
        assert (res.lower_bound[free] > free_tolerance(np.float32)).all()
    # native: the groups before the state's first colliding one are exact, the rest refused
    first = np.where(full.collide.any(1), full.collide.argmax(1), full.collide.shape[1])
    native = run(robot, q, np.float32, "native", check_only=True)
    for s, f in enumerate(first):
        assert not native.collide[s, :f].any() and native.collide[s, f:].all()
    assert (first < full.collide.shape[1]).any() and (first == full.collide.shape[1]).any()


@needs_native
@pytest.mark.sanitize
def test_groups_not_checked_are_skipped():
    robot = dlgjk_jax.load_robot("four_arm")
    q = states(robot, 8, seed=5)
    full = run(robot, q, np.float32, "native")
    check = np.arange(len(robot.pairs)) % 2 == 0
    for backend in BACKENDS:
        part = run(robot, q, np.float32, backend, check=check)
        np.testing.assert_array_equal(part.collide[:, check], full.collide[:, check])
        np.testing.assert_allclose(part.distance[:, check], full.distance[:, check], atol=2e-5)
        assert (part.distance[:, ~check] == np.inf).all()
        assert (part.lower_bound[:, ~check] == np.inf).all()
        assert not part.collide[:, ~check].any() and part.converged[:, ~check].all()


@needs_native
@pytest.mark.parametrize("backend", [pytest.param("native", marks=pytest.mark.sanitize), "jax"])
def test_bad_input_collides_or_raises(backend):
    robot = dlgjk_jax.load_robot("four_arm")
    col_a, col_b, owner, groups = chunk_tables(robot, robot.pairs)
    tables = [jnp.asarray(collider_tables(robot)[k], jnp.float32) for k in STATIC]
    rot, trans = collider_poses(robot, jnp.asarray(robot.lower, jnp.float32))
    g = groups.shape[0]
    tol = free_tolerance(np.float32)
    with pytest.raises(ValueError, match="owner"):
        grouped.grouped_check(*tables, rot, trans, col_a, col_b, owner + g, n_groups=g,
                              free_tolerance=tol)  # fmt: skip
    with pytest.raises(ValueError, match="segment"):
        grouped.grouped_check(*tables[:3], tables[3][:, :1], tables[4], rot, trans, col_a,
                              col_b, owner, n_groups=g, free_tolerance=tol)  # fmt: skip
    with pytest.raises(ValueError, match="free_tolerance"):
        grouped.grouped_check(*tables, rot, trans, col_a, col_b, owner, n_groups=g,
                              free_tolerance=float("nan"))  # fmt: skip

    def traced(r, t, a, o, backend, check_only=False):
        return grouped.grouped_check(*tables, r, t, a, col_b, o, n_groups=g, free_tolerance=tol,
                                     check_only=check_only, backend=backend)  # fmt: skip

    fn = jax.jit(traced, static_argnames=("backend", "check_only"))
    if backend == "native":
        with pytest.raises(Exception, match="owner holds group"):  # refused inside the kernel
            jax.block_until_ready(fn(rot, trans, col_a, owner.at[0].set(g), "native"))
    bad_col = col_a.at[0].set(len(robot.colliders))  # a traced index out of range
    nan_pose = trans.at[int(col_a[-1])].set(jnp.nan)  # a non-finite pose
    for check_only in (False, True):
        res = fn(rot, trans, bad_col, owner, backend, check_only)
        assert bool(res.collide[int(owner[0])]), check_only
        res = fn(rot, nan_pose, col_a, owner, backend, check_only)
        assert bool(res.collide[int(owner[-1])]), check_only


@needs_native
@pytest.mark.sanitize
def test_nested_vmap_and_thread_count(monkeypatch):
    robot = dlgjk_jax.load_robot("example:baxter")
    q = states(robot, 12, seed=6).reshape(2, 12, -1)
    flat = run(robot, q.reshape(24, -1), np.float32, "native")
    col_a, col_b, owner, groups = chunk_tables(robot, robot.pairs)
    tables = [jnp.asarray(collider_tables(robot)[k], jnp.float32) for k in STATIC]

    def one(x):
        rot, trans = collider_poses(robot, x)
        return grouped.grouped_check(*tables, rot, trans, col_a, col_b, owner,
                                     n_groups=groups.shape[0], backend="native",
                                     free_tolerance=free_tolerance(np.float32))  # fmt: skip

    nested = jax.tree.map(np.asarray, jax.jit(jax.vmap(jax.vmap(one)))(jnp.asarray(q, jnp.float32)))
    for a, b in zip(nested, flat, strict=True):
        np.testing.assert_array_equal(a.reshape(b.shape), b)
    monkeypatch.setenv("DLGJK_THREADS", "1")
    single = run(robot, q.reshape(24, -1), np.float32, "native")
    for a, b in zip(single, flat, strict=True):
        np.testing.assert_array_equal(a, b)


@needs_native
def test_an_overlapping_first_pair_beside_an_unchecked_group():
    """Group 0's only pair overlaps (d1 = 0) and is pair 0; group 1 is not checked, and
    group 2 has a NaN bound beside a finite one: both kernels give distance 0, a bound
    of 0 and a collision for group 0, skip group 1, and collide on group 2."""
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], np.float32)
    table = np.stack([cube, cube + 0.5, cube + 3.0, cube - 3.0]) * 0.1  # 0 and 1 overlap
    center = table.mean(1)
    radius = np.linalg.norm(table - center[:, None], axis=-1).max(1)
    segment = np.stack([center, center], 1)
    rot = np.tile(np.eye(3, dtype=np.float32), (4, 1, 1))
    trans = np.zeros((4, 3), np.float32)
    trans_nan = trans.copy()
    trans_nan[3] = np.nan
    col_a, col_b = np.array([0, 0, 2, 1], np.int32), np.array([1, 2, 3, 2], np.int32)
    owner = np.array([0, 1, 2, 2], np.int32)
    check = np.array([True, False, True])
    for backend in ("native", "jax"):
        fn = jax.jit(lambda *ops, b=backend: grouped.grouped_check(
            *ops, free_tolerance=free_tolerance(np.float32), backend=b))  # fmt: skip
        ops = (table, center, radius, segment, radius, rot, trans_nan, col_a, col_b, owner, check)
        res = jax.tree.map(np.asarray, fn(*ops))
        assert res.distance[0] == 0 and res.lower_bound[0] == 0 and res.collide[0], backend
        assert res.distance[1] == np.inf and not res.collide[1] and res.converged[1], backend
        assert res.collide[2], backend
