"""StateCheck, the guard's direct native call: the verdicts of the jitted guard_exact on
both kernels (custom calls and pure JAX), and coal's float64 judgement of each state."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking import state_check
from dlgjk_jax._src.learning.guard import guard_exact
from dlgjk_jax.judges import coal_pair_distances, hull_judge

pytest.importorskip("coal")

needs_native = pytest.mark.skipif(not state_check.available(), reason="needs the native kernel")


def states(robot, n, seed):
    """(2n, n_joints) float32: uniform states and states pulled toward the home."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(*robot.sample_range, (n, robot.n_joints))
    home = 0.5 * (robot.lower + robot.upper)
    return np.concatenate([q, 0.5 * (q + home)]).astype(np.float32)


@needs_native
@pytest.mark.parametrize("robot_name", ["four_arm", "example:baxter"])
def test_direct_call_equals_guard_exact_and_coal(robot_name):
    robot = dlgjk_jax.load_robot(robot_name)
    direct = state_check.StateCheck(robot, robot.pairs)
    q = states(robot, 40, seed=8)
    rng = np.random.default_rng(9)
    masks = rng.random((len(q), len(robot.pairs))) < 0.7
    masks[: len(q) // 4] = True
    got = np.array([direct.collides(x, m) for x, m in zip(q, masks, strict=True)])
    for backend in ("native", "jax"):
        fn = jax.jit(lambda x, m, b=backend: guard_exact(robot, robot.pairs, x, m, backend=b))
        pairs = zip(q, masks, strict=True)
        want = np.array([bool(fn(jnp.asarray(x), jnp.asarray(m))) for x, m in pairs])
        np.testing.assert_array_equal(got, want, err_msg=backend)
    assert got.any() and (~got).any()
    truth = np.array([coal_pair_distances(robot, x) for x in q])  # float64 judge
    hits = ((truth <= 0) & masks).any(1)
    assert not (hits & ~got).any(), "a false 'free'"
    assert not direct.collides(q[0], np.zeros(len(robot.pairs), bool))  # nothing checked


@needs_native
@pytest.mark.sanitize
def test_bad_buffers_are_refused():
    robot = dlgjk_jax.load_robot("four_arm")
    direct = state_check.StateCheck(robot, robot.pairs)
    q, check = states(robot, 1, seed=1)[0], np.ones(len(robot.pairs), bool)
    for bad_q, bad_check in (
        (q.astype(np.float64), check),
        (q[:-1], check),
        (np.repeat(q, 2)[::2], check),  # not contiguous
        (q, check[:-1]),
        (q, check.astype(np.int8)),
        (list(q), check),
    ):
        with pytest.raises(ValueError, match="q|check"):
            direct.collides(bad_q, bad_check)
    nan = q.copy()
    nan[0] = np.nan  # unvalidated NaN (the guard refuses it earlier): not certified free
    assert direct.collides(nan, check)


def test_unavailable_without_the_native_kernel(monkeypatch):
    monkeypatch.setenv("DLGJK_NATIVE", "0")
    assert not state_check.available()
    with pytest.raises(RuntimeError, match="native kernel"):
        state_check.StateCheck(dlgjk_jax.load_robot("four_arm"), (("LF", "RF"),))


def _guards(robot, monkeypatch):
    """(native Guard: one C call per command, fallback Guard: NumPy + jitted step)."""
    from dlgjk_jax import Guard

    native = Guard.pretrained(robot)
    monkeypatch.setenv("DLGJK_NATIVE", "0")
    fallback = Guard.pretrained(robot)
    monkeypatch.delenv("DLGJK_NATIVE")
    assert native._direct is not None and fallback._direct is None
    return native, fallback


@needs_native
def test_the_c_first_level_equals_the_numpy_twin_beyond_the_rounding_bound(monkeypatch):
    """Both first levels sum DLNet in float32 in different orders; they must agree on
    every state whose exact logit is farther from K than the proven bound
    (`threshold.logit_error_bound`), and those close to K must be rare."""
    from dlgjk_jax._src.learning import threshold
    from dlgjk_jax._src.learning.dlnet import dense_layers
    from dlgjk_jax._src.learning.model_file import snap_to_grid
    from dlgjk_jax._src.learning.reduction import reduced_coordinates

    from .helpers import grid_states

    robot = dlgjk_jax.load_robot("four_arm")
    native, fallback = _guards(robot, monkeypatch)
    rng = np.random.default_rng(4)
    q = np.concatenate(
        [
            rng.uniform(robot.lower, robot.upper, (3000, robot.n_joints)),
            grid_states(robot, rng, 500),
        ]
    ).astype(np.float32)
    got = np.array([native.at_risk(x) for x in q])
    want = np.array([fallback.at_risk(x) for x in q])
    close = np.zeros_like(got)
    for p, (pair, model) in enumerate(zip(robot.pairs, native._cascade.models, strict=True)):
        x = model.normaliser(snap_to_grid(model, reduced_coordinates(robot, pair, q).astype(float)))
        bound, logit = threshold.logit_error_bound(dense_layers(model.params), x, 1e-6)
        close[:, p] = np.abs(logit - model.logit_k) <= bound
    assert close.mean() < 0.01
    np.testing.assert_array_equal(got[~close], want[~close])
    assert got.any() and (~got).any()


@needs_native
def test_guard_allow_in_one_c_call_equals_the_fallback_guard_and_exact_check(monkeypatch):
    from .helpers import near_contact_states

    robot = dlgjk_jax.load_robot("four_arm")
    native, fallback = _guards(robot, monkeypatch)
    rng = np.random.default_rng(6)
    q = np.concatenate(
        [
            rng.uniform(robot.lower, robot.upper, (300, robot.n_joints)),
            near_contact_states(robot, rng, 40),
        ]
    )
    got = np.array([native.allow(x) for x in q])
    np.testing.assert_array_equal(got, [fallback.allow(x) for x in q])
    np.testing.assert_array_equal(
        got, ~dlgjk_jax.exact_check(robot, q.astype(np.float32)).collision
    )
    assert got.any() and (~got).any()
    # the command as given: float32, float64, integers; limits in the command's dtype
    free = q[np.flatnonzero(got)[0]]
    for dtype in (np.float32, np.float64):
        assert native.allow(free.astype(dtype)) is fallback.allow(free.astype(dtype)) is True
    assert native.allow([0] * robot.n_joints) == fallback.allow([0] * robot.n_joints)
    j = int(np.argmax(robot.upper - robot.lower))
    for value, valid in ((robot.upper[j] + 5e-8, True), (robot.upper[j] + 1e-6, False)):
        edge = free.copy()
        edge[j] = value
        if valid:
            assert native.allow(edge) == fallback.allow(edge)
        else:
            with pytest.raises(ValueError, match="invalid joint value"):
                native.allow(edge)
            assert native.allow(edge, on_invalid="collision") is False
    for bad in (np.nan, np.inf, -np.inf):
        edge = free.copy()
        edge[0] = bad
        with pytest.raises(ValueError, match="invalid joint value"):
            native.allow(edge)
        assert native.allow(edge, on_invalid="collision") is False
    with pytest.raises(ValueError, match="complex"):
        native.allow(free.astype(complex))


@needs_native
@pytest.mark.sanitize
def test_bad_first_level_tables_are_refused():
    from dlgjk_jax import Guard
    from dlgjk_jax._src.learning.guard import first_level_tables

    robot = dlgjk_jax.load_robot("four_arm")
    guard = Guard.pretrained(robot)
    good = first_level_tables(robot, robot.pairs, guard._cascade.models)
    q32 = np.zeros(robot.n_joints, np.float32)
    with pytest.raises(ValueError, match="first_level.logit_k"):
        state_check.StateCheck(
            robot, robot.pairs, first_level=good._replace(logit_k=good.logit_k.astype(np.float32))
        )
    with pytest.raises(ValueError, match="first_level.grid"):
        state_check.StateCheck(robot, robot.pairs, first_level=good._replace(grid=good.grid[:, :4]))
    joints = good.joints.copy()
    joints[1, 2] = robot.n_joints
    widths = good.widths.copy()
    widths[0, -1] = 2
    grid = good.grid.copy()
    grid[2, 1, 0] = 0.0  # a step of 0
    infinite = good.grid.copy()
    infinite[0, 3, 1] = np.inf  # an infinite centre
    for bad in (
        good._replace(joints=joints),
        good._replace(widths=widths),
        good._replace(param_offset=good.param_offset + len(good.params)),
        good._replace(grid=grid),
        good._replace(grid=infinite),
    ):
        direct = state_check.StateCheck(robot, robot.pairs, first_level=bad)
        with pytest.raises(RuntimeError, match="refused"):
            direct.at_risk(q32)
        with pytest.raises(RuntimeError, match="refused"):
            direct.guard_step(q32.astype(np.float64), np.float64)
    direct = state_check.StateCheck(robot, robot.pairs, first_level=good)
    with pytest.raises(ValueError, match="q must be a float64"):
        direct.guard_step(q32, np.float32)
    assert (
        direct.guard_step(np.full(robot.n_joints, np.nan), np.float64) == state_check.GUARD_INVALID
    )


@needs_native
@pytest.mark.parametrize("robot_name", ["four_arm", "example:baxter"])
def test_pair_verdicts_are_each_collider_pairs_own(robot_name):
    """Each collider pair's verdict, with no stop at the first colliding pair: equal to
    the pure-JAX fused kernel with one group per collider pair (distance mode), and
    never "free" where coal on the same hulls (float64) puts the pair in contact."""
    from dlgjk_jax._src.checking import pair_survey

    robot = dlgjk_jax.load_robot(robot_name)
    direct = state_check.StateCheck(robot, robot.pairs)
    q = states(robot, 12, seed=21)
    got = np.array([direct.pair_verdicts(x) for x in q])
    assert got.shape == (len(q), direct.n_collider_pairs)
    want = np.asarray(pair_survey._chunk_collisions(robot, jnp.asarray(q), backend="jax"))
    np.testing.assert_array_equal(got, want)
    judge = np.array([hull_judge(robot).collider_pair_distances(x) for x in q])
    assert judge.shape == got.shape and not ((judge <= 0) & ~got).any(), "a false 'free'"
    assert got.any() and (~got).any()
    with pytest.raises(ValueError, match="q must be a float32 array"):
        direct.pair_verdicts(q[0][:-1])


@needs_native
@pytest.mark.sanitize
def test_pair_verdicts_agree_with_the_state_verdict():
    """The direct per-pair entry under the sanitizers: some pair collides exactly where
    the state's check says so, and every pair that a NaN joint moves is not free."""
    robot = dlgjk_jax.load_robot("four_arm")
    direct = state_check.StateCheck(robot, robot.pairs)
    every = np.ones(len(robot.pairs), bool)
    for x in states(robot, 8, seed=22):
        assert direct.pair_verdicts(x).any() == direct.collides(x, every)
    nan = states(robot, 1, seed=23)[0]
    joint = int(np.flatnonzero(robot.arm_joints().any(0))[0])  # a joint that moves colliders
    nan[joint] = np.nan
    moved = robot.arm_joints()[:, joint]  # the arms it moves
    col_a, col_b, _ = dlgjk_jax.collider_pair_table(robot)
    arm = np.array([robot.arm_index(c.arm) for c in robot.colliders])
    touched = moved[arm[col_a]] | moved[arm[col_b]]
    assert touched.any() and direct.pair_verdicts(nan)[touched].all()
