"""The trajectory cost (signed-distance hinge, limits, smoothness) against coal and
closed forms, its gradient against central differences, and `optimize_paths`' found
paths judged by coal on densely sampled motions."""

import jax
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import optimize_paths, path_cost

pytest.importorskip("coal")
from dlgjk_jax.judges import hull_judge  # noqa: E402


@pytest.fixture(scope="module")
def four_arm():
    return dlgjk_jax.load_robot("four_arm")


def test_path_cost_terms_match_coal_and_closed_forms(four_arm):
    robot = four_arm
    rng = np.random.default_rng(0)
    lower, upper = robot.sample_range
    paths = rng.uniform(lower, upper, (3, 5, robot.n_joints))
    paths[0, 2, 0] = upper[0] + 0.3  # beyond a limit
    margin = 0.02
    # 8 of the 27 collider pairs per waypoint, nearest by GJK's distance: the cost over
    # every pair, as no waypoint has more than 8 within the margin (coal's count)
    cost = path_cost(robot, paths.astype(np.float32), margin, epa_iterations=32, nearest=8)
    judge = hull_judge(robot)
    sd = np.array([[judge.collider_pair_distances(s) for s in path] for path in paths])
    assert 1 < (sd < margin).sum(2).max() <= 8 < sd.shape[2]
    collision = np.maximum(margin - sd, 0).sum((1, 2))
    np.testing.assert_allclose(cost.collision, collision, atol=2e-4 * sd.shape[2], rtol=1e-3)
    assert cost.collision[np.argmin(sd.min((1, 2)))] > 0
    np.testing.assert_allclose(cost.clearance, sd.min((1, 2)), atol=1e-4)
    beyond = np.maximum(paths - robot.upper, 0) + np.maximum(robot.lower - paths, 0)
    np.testing.assert_allclose(cost.limits, (beyond**2).sum((1, 2)), rtol=1e-5)
    assert cost.limits[0] == pytest.approx(0.09, rel=1e-4) and cost.limits[1] == 0
    np.testing.assert_allclose(
        cost.smoothness, (np.diff(paths, axis=1) ** 2).sum((1, 2)), rtol=1e-5
    )
    np.testing.assert_allclose(
        cost.total, cost.collision + 100 * cost.limits + cost.smoothness, rtol=1e-6
    )
    with pytest.raises(ValueError, match="path_cost"):
        path_cost(robot, paths[0], margin)
    with pytest.raises(ValueError, match="margin"):
        path_cost(robot, paths, -1.0)
    with pytest.raises(ValueError, match="count must be >= 1"):
        path_cost(robot, paths, margin, nearest=0)


def test_path_cost_gradient_matches_central_differences(four_arm):
    """float64, a path through overlapping and separated pairs: d total / d path by
    jax.grad against central differences on every third joint of the middle waypoint."""
    robot = four_arm
    rng = np.random.default_rng(1)
    lower, upper = robot.sample_range
    with jax.enable_x64(True):
        path = rng.uniform(lower, upper, (1, 3, robot.n_joints))
        cost_of = jax.jit(lambda p: path_cost(robot, p, 0.05, epa_iterations=32))
        total = lambda p: cost_of(p).total[0]  # noqa: E731 (one compiled cost, reused)
        cost = cost_of(path)
        assert cost.collision[0] > 0 and cost.clearance[0] < 0  # an overlap is on it
        grad = np.asarray(jax.grad(total)(path))
        h = 1e-6
        for t in (1,):  # the middle waypoint: collision, limit and smoothness terms
            for j in range(0, robot.n_joints, 3):
                e = np.zeros_like(path)
                e[0, t, j] = h
                fd = (float(total(path + e)) - float(total(path - e))) / (2 * h)
                assert grad[0, t, j] == pytest.approx(fd, abs=1e-4, rel=1e-3), (t, j)
        assert np.abs(grad).max() > 0


def _straight_problem(robot, rng):
    """A start and goal certified free whose straight motion collides."""
    lower, upper = robot.sample_range
    for _ in range(2000):
        ends = rng.uniform(lower, upper, (2, robot.n_joints)).astype(np.float32)
        path = np.linspace(ends[0], ends[1], 12)[None].astype(np.float32)
        res = dlgjk_jax.check_paths(robot, path, segments=False)
        if not res.collision[0, [0, -1]].any() and res.collision[0].mean() >= 0.3:
            return path
    raise AssertionError("no problem found")


def test_optimize_paths_finds_certified_paths_that_coal_confirms(four_arm):
    robot = four_arm
    rng = np.random.default_rng(4)  # a problem found in a round (success rates: bench trajopt)
    path = _straight_problem(robot, rng)  # 12 waypoints: the problem
    path = np.linspace(path[0, 0], path[0, -1], 32)[None].astype(np.float32)  # 0.05 rad steps
    res = optimize_paths(robot, path, seeds=1)  # notebook 06's size: one compiled descent
    assert res.paths.shape == (2, *path.shape[1:]) and res.free.shape == (2,)
    assert res.found, "no certified path"
    np.testing.assert_array_equal(res.path[[0, -1]], path[0, [0, -1]])  # endpoints kept
    assert dlgjk_jax.check_paths(robot, res.path[None], segments=True).free[0]
    # the judge: coal (float64, our hulls) on the motion sampled every 2 mrad
    judge = hull_judge(robot)
    for a, b in zip(res.path[:-1], res.path[1:], strict=True):
        n = int(np.ceil(np.abs(b - a).max() / 2e-3)) + 1
        for s in np.linspace(0, 1, n):
            assert not judge.collides(a + s * (b - a)), "a found path collides"
    hit = np.flatnonzero(dlgjk_jax.check_paths(robot, path, segments=False).collision[0])
    bad = path.copy()
    bad[0, 0] = path[0, hit[0]]  # a colliding state as the start
    with pytest.raises(ValueError, match="path 0: its start"):
        optimize_paths(robot, bad)
    with pytest.raises(ValueError, match="seeds"):
        optimize_paths(robot, path, seeds=-1)
