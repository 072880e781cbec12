"""StateCheck, the guard's direct native call: the verdicts of the jitted guard_exact on
both kernels (custom calls and pure JAX), and coal's float64 judgement of each state."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax.checking import state_check
from dlgjk_jax.learning.guard import guard_exact
from dlgjk_jax.testing import coal_pair_distances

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
