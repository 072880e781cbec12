"""`repair_path`: a colliding path becomes free by `exact_check` (the independent
reference), with endpoints fixed and joint limits kept, or it says it could not."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax.checking.repair import repair_path

pytestmark = pytest.mark.slow  # minutes of compilation or training

CLEARANCE = 0.005


def colliding_path(robot, rng, pair=("LF", "RF"), states=12):
    """A path from a state free by >= 2 cm through a colliding waypoint to another such
    state (linear in joint space on both legs), moving only the pair's lifts and
    shoulders; other joints at mid-range."""

    def sample(n):
        q = np.tile((robot.lower + robot.upper) / 2, (n, 1))
        for arm in pair:
            for joint in ("lift", "shoulder"):
                j = robot.joint_index(arm, joint)
                q[:, j] = rng.uniform(robot.lower[j], robot.upper[j], n)
        return q, dlgjk_jax.exact_check(robot, q.astype(np.float32))

    q, res = sample(256)
    free = q[~res.collision & (res.distance > 0.02)]  # every arm pair free by 2 cm
    hit = q[res.pair_collision[:, robot.pair_index(pair)]]
    a, b, c = free[0], free[1], hit[0]
    t = np.linspace(0, 1, states // 2, endpoint=False)[:, None]
    legs = [(1 - t) * a + t * c, (1 - t) * c + t * b, b[None]]
    return np.concatenate(legs).astype(np.float32)


def test_repair_makes_every_state_free(robot, rng):
    path = colliding_path(robot, rng)
    out = repair_path(robot, path, clearance=CLEARANCE)
    assert out.ok, (out.distance, out.steps)
    np.testing.assert_array_equal(out.path[[0, -1]], path[[0, -1]])
    assert np.all(out.path >= robot.lower.astype(np.float32))
    assert np.all(out.path <= robot.upper.astype(np.float32))
    ref = dlgjk_jax.exact_check(robot, out.path)
    assert not ref.collision.any()
    assert ref.distance.min() >= CLEARANCE
    assert out.initial_distance.min() == 0.0  # it did collide


def test_repair_reports_failure_and_bad_endpoints(robot, rng):
    path = colliding_path(robot, rng)
    out = repair_path(robot, path, clearance=CLEARANCE, steps=1, rounds=1, learning_rate=1e-6)
    assert not out.ok  # one tiny step cannot clear it, and it says so
    bad = path.copy()
    bad[0] = path[len(path) // 2]
    with pytest.raises(ValueError, match="endpoint"):
        repair_path(robot, bad)
