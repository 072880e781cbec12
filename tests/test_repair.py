"""`repair_path`: a colliding path becomes free by `exact_check` (the independent
reference), with endpoints fixed and joint limits kept, or it says it could not."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking.repair import repair_path

from .helpers import colliding_path

pytestmark = pytest.mark.slow  # minutes of compilation or training

CLEARANCE = 0.005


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
