"""collider_pair_distances, judged by Pinocchio's computeDistances over a GeometryModel of
our hulls (Baxter, float64, Pinocchio's own kinematics) and by coal on four_arm's hulls;
witness points checked against coal's distance from each point to its collider."""

import jax
import numpy as np
import pytest
from scipy.spatial import ConvexHull

import dlgjk_jax
from dlgjk_jax._src.geometry.gjk_distance import RELATIVE_GAP_EPS
from dlgjk_jax.judges import coal_pair_distances

pytest.importorskip("coal")

TOL_M = 2e-5  # GJK's float32 tolerance plus the posing's rounding, metre-scale robots
REL_GAP = RELATIVE_GAP_EPS * np.finfo(np.float32).eps  # GJK stops within this of d


def states(robot, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(*robot.sample_range, (n, robot.n_joints))
    home = 0.5 * (robot.lower + robot.upper)
    return np.concatenate([q, 0.5 * (q + home)]).astype(np.float32)


def test_every_collider_pair_matches_pinocchio_compute_distances():
    pytest.importorskip("pinocchio")
    from dlgjk_jax.judges import PinocchioReference

    robot = dlgjk_jax.load_robot("example:baxter")
    judge = PinocchioReference(robot)  # our hulls, exactly our collider pairs, in order
    col_a, col_b, arm_pair = dlgjk_jax.collider_pair_table(robot)
    np.testing.assert_array_equal(arm_pair, judge.pair_owner)
    pool = states(robot, 1000, seed=3)
    hits = dlgjk_jax.exact_check(robot, pool).collision
    q = np.concatenate([pool[hits][:12], pool[~hits][:28]])  # some pairs overlap
    want = judge.distances(q.astype(np.float64))  # (S, K), < 0 inside
    got = jax.vmap(lambda x: dlgjk_jax.collider_pair_distances(robot, x))(q)
    distance, lower, collision = (
        np.asarray(a) for a in (got.distance, got.lower_bound, got.collision)
    )
    apart = want > TOL_M
    np.testing.assert_allclose(distance[apart], want[apart], rtol=REL_GAP, atol=TOL_M)
    assert np.all(lower[apart] <= want[apart] + TOL_M)  # a lower bound
    assert np.all(collision[want <= 0])  # every overlapping pair collides
    assert not np.any(collision[want > 1e-4])  # and no clearly free one does
    assert apart.any() and (want <= 0).any()
    gap = np.linalg.norm(np.asarray(got.point_a) - np.asarray(got.point_b), axis=-1)
    np.testing.assert_allclose(gap[apart], distance[apart], atol=1e-6)


def test_witness_points_lie_on_their_colliders_and_check_state_reduces_the_pairs():
    robot = dlgjk_jax.load_robot("four_arm")
    col_a, col_b, arm_pair = dlgjk_jax.collider_pair_table(robot)
    frames = None
    for x in states(robot, 6, seed=5):
        res = dlgjk_jax.collider_pair_distances(robot, x)
        with jax.enable_x64(True):
            frames = np.asarray(dlgjk_jax.forward_kinematics(robot, x.astype(np.float64)))
        for k in range(len(col_a)):
            if res.collision[k]:
                continue
            for c, point in ((col_a[k], res.point_a[k]), (col_b[k], res.point_b[k])):
                f = frames[robot.colliders[c].link]
                faces = ConvexHull(robot.colliders[c].points @ f[:3, :3].T + f[:3, 3]).equations
                assert np.max(faces[:, :3] @ np.asarray(point, np.float64) + faces[:, 3]) < TOL_M
        state = dlgjk_jax.check_state(robot, x)
        per_pair = np.full(len(robot.pairs), np.inf)
        np.minimum.at(per_pair, arm_pair, np.asarray(res.distance))
        np.testing.assert_array_equal(np.asarray(state.pair_distance), per_pair)
        truth = coal_pair_distances(robot, x)
        assert not np.any(np.asarray(state.pair_collision) < (truth <= 0))  # no false free
    with pytest.raises(ValueError, match="one configuration"):
        dlgjk_jax.collider_pair_distances(robot, np.zeros((2, robot.n_joints)))
    bad = np.zeros(robot.n_joints, np.float32)
    bad[0] = np.nan
    assert np.asarray(dlgjk_jax.collider_pair_distances(robot, bad).collision).all()
