"""DLGJK (two-level) verdicts equal the exact checker's; the gate skips work; bad
input never yields 'free'."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import DLGJK

from .helpers import grid_states, near_contact_states


@pytest.fixture(scope="module")
def checker(robot):
    return DLGJK.pretrained(robot)


@pytest.mark.slow
def test_verdicts_equal_exact_check(robot, checker, rng):
    q = np.concatenate(
        [
            rng.uniform(robot.lower, robot.upper, (3000, robot.n_joints)).astype(np.float32),
            near_contact_states(robot, rng, 1500),
            grid_states(robot, rng, 1000, off_grid=False),
        ]
    )
    exact = dlgjk_jax.exact_check(robot, q)
    two = checker.check(q)
    np.testing.assert_array_equal(two.collision, exact.collision)
    np.testing.assert_array_equal(two.pair_collision, exact.pair_collision)
    checked = two.at_risk
    np.testing.assert_allclose(two.pair_distance[checked], exact.pair_distance[checked], atol=1e-6)
    assert (two.gjk_calls < len(q)).all() and (two.gjk_calls > 0).all()
    assert exact.collision.any() and (~exact.collision).any()


@pytest.mark.slow
@pytest.mark.parametrize("batch", [(), (1,), (3, 2)])
def test_batch_shapes(robot, checker, rng, batch):
    q = rng.uniform(robot.lower, robot.upper, batch + (robot.n_joints,)).astype(np.float32)
    res = checker.check(q)
    assert res.collision.shape == batch and res.pair_collision.shape == batch + (3,)
    np.testing.assert_array_equal(res.collision, dlgjk_jax.exact_check(robot, q).collision)


@pytest.mark.slow
def test_bad_input_is_never_free(robot, checker):
    q = np.tile(((robot.lower + robot.upper) / 2).astype(np.float32), (3, 1))
    q[0, 2] = np.nan
    q[1, 0] = robot.upper[0] + 0.1
    with pytest.raises(ValueError, match="invalid joint value"):
        checker.check(q)
    res = checker.check(q, on_invalid="collision")
    assert res.collision[0] and res.collision[1]
    with pytest.raises(ValueError, match="shape"):
        checker.check(q[:, :5])


@pytest.mark.slow
def test_subset_of_pairs_equals_exact_check_of_those_pairs(robot, checker, rng):
    pair = ("RF", "RS")
    sub = DLGJK(robot, checker.models, pairs=[pair])
    q = near_contact_states(robot, rng, 300)
    want = dlgjk_jax.exact_check(robot, q, pairs=[pair])
    got = sub.check(q)
    np.testing.assert_array_equal(got.collision, want.collision)
    assert got.pair_collision.shape == (len(q), 1) and got.gjk_calls.shape == (1,)
    assert want.collision.any() and (~want.collision).any()
    with pytest.raises(ValueError, match="is not an arm pair"):
        DLGJK(robot, checker.models, pairs=[("LF", "RS")])


@pytest.mark.slow
def test_guard_verdicts_equal_the_batched_checker(robot, checker, rng, kernel):
    from dlgjk_jax import Guard

    guard = Guard(robot, checker.models)
    q = np.concatenate(
        [
            rng.uniform(robot.lower, robot.upper, (150, robot.n_joints)).astype(np.float32),
            near_contact_states(robot, rng, 50),
        ]
    )
    want = ~dlgjk_jax.exact_check(robot, q).collision
    got = np.array([guard.allow(x) for x in q])
    np.testing.assert_array_equal(got, want)
    assert want.any() and (~want).any()
    bad = q[0].copy()
    bad[3] = np.inf
    with pytest.raises(ValueError, match="invalid joint value"):
        guard.allow(bad)
    assert guard.allow(bad, on_invalid="collision") is False
    with pytest.raises(ValueError, match="shape"):
        guard.allow(q[:2])


@pytest.mark.slow
def test_guard_first_level_equals_the_batched_first_level(robot, checker, rng):
    """The guard's NumPy block network (three DLNets in one) gives the jitted batched
    first level's at-risk verdict on every state, on and off the grid."""
    from dlgjk_jax import Guard

    guard = Guard(robot, checker.models)
    q = np.concatenate(
        [
            rng.uniform(robot.lower, robot.upper, (4000, robot.n_joints)).astype(np.float32),
            grid_states(robot, rng, 2000),
            grid_states(robot, rng, 2000, off_grid=False),
        ]
    )
    want = checker.at_risk(q)
    got = np.array([guard.at_risk(x) for x in q])
    np.testing.assert_array_equal(got, want)
    assert want.any() and (~want).any()
