"""`exact_collides`, verdicts only (check mode, stopping at a state's first colliding
arm pair), on both kernels: the verdicts of `exact_check` on the native kernel (one
pure-JAX compile fewer; test_exact_check compares the two kernels' `exact_check`), on
uniform states and on both sides of the contact boundary, and never "free" where coal
(float64, our hulls) finds contact; on four_arm, a whole URDF robot, and each with a
scene."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax.judges import hull_judge

from .helpers import native_where_built

pytest.importorskip("coal")


@pytest.mark.parametrize(
    "robot_name, kernel",
    [("four_arm", "native"), ("four_arm", "jax"), ("example:baxter", "native"),
     ("example:baxter", "jax")],
    indirect=["kernel"],
)  # fmt: skip
def test_verdicts_equal_exact_check_and_coal(robot_name, kernel, tmp_path):
    scene = tmp_path / "table.yaml"
    scene.write_text("objects:\n  - {name: table, box: [0.9, 1.6, 0.05], frame: base, "
                     "pose: {xyz: [0.85, 0, -0.18]}}\n")  # fmt: skip
    robots = [dlgjk_jax.load_robot(robot_name, scene=scene)]
    if kernel == "native":  # the pure-JAX kernel compiles for seconds: the scene's robot only
        robots.append(dlgjk_jax.load_robot(robot_name))
    for robot in robots:
        lower, upper = robot.sample_range
        q = np.random.default_rng(3).uniform(lower, upper, (300, robot.n_joints))
        q = np.concatenate([q.astype(np.float32), _at_the_boundary(robot, q[:200])])
        got = dlgjk_jax.exact_collides(robot, q)
        with native_where_built():
            np.testing.assert_array_equal(got, dlgjk_jax.exact_check(robot, q).collision)
        assert got.shape == (len(q),) and got[300:].any() and (~got[300:]).any()
        judge = hull_judge(robot)
        sample = np.r_[0:100, 300 : len(q)]
        hit = np.array([judge.collider_pair_distances(q[i]).min() <= 0 for i in sample])
        assert not (hit & ~got[sample]).any(), "a false 'free'"


def _at_the_boundary(robot, q):
    """States on both sides of the contact boundary: the ends of 12 bisection steps
    between free and colliding states of `q` (float32), where a GJK that stops early is
    most likely to differ. Bisected with the native kernel where there is one (fast to
    compile); the test then compares both kernels on them."""
    q = q.astype(np.float32)
    with native_where_built():
        hit = dlgjk_jax.exact_collides(robot, q)
        n = min(hit.sum(), (~hit).sum(), 40)
        free, coll = q[~hit][:n], q[hit][:n]
        for _ in range(12):
            mid = (0.5 * (free + coll)).astype(np.float32)
            mid_hit = dlgjk_jax.exact_collides(robot, mid)[:, None]
            free, coll = np.where(mid_hit, free, mid), np.where(mid_hit, mid, coll)
    return np.concatenate([free, coll])


def test_batch_shapes_and_invalid_states():
    robot = dlgjk_jax.load_robot("four_arm")
    q = np.random.default_rng(5).uniform(robot.lower, robot.upper, (2, 3, 16))
    assert dlgjk_jax.exact_collides(robot, q).shape == (2, 3)
    q[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="invalid joint value"):
        dlgjk_jax.exact_collides(robot, q)
    assert dlgjk_jax.exact_collides(robot, q, on_invalid="collision")[0, 0]


# A PR2 state (geometry="auto") where the native distance-mode GJK of one collider pair
# (pieces of the two shoulder pan links, 0.122 m apart) cycles one iteration short of its
# relative gap, so `exact_check` says "collision" by the safety rule; the check mode
# certifies the separation and stops.
CYCLING_PR2 = [0.05817471072077751, -2.4799671173095703, 0.09876833856105804,
               0.8663093447685242, -1.6797165870666504, -0.19651758670806885,
               -1.9713729619979858, -0.23781074583530426, -0.7813522219657898,
               -1.6885040998458862, -1.209030032157898, 0.42694586515426636,
               1.5513594150543213, 0.9875877499580383, -0.48840007185935974,
               2.9578256607055664, -1.2941287755966187, -1.0110379457473755,
               -2.7702760696411133, 0.3027612268924713]  # fmt: skip


@pytest.mark.slow
def test_check_mode_may_certify_what_an_unconverged_distance_mode_refused():
    """Where `exact_check` and `exact_collides` differ, `exact_check` did not converge
    and `exact_collides` is free, and coal (float64, our hulls) puts every collider pair
    more than 0.1 m apart: a false alarm of the distance mode, never a false "free" of
    the check mode. Both kernels give this state the same check-mode verdict."""
    robot = dlgjk_jax.load_robot("example:pr2", geometry="auto")
    q = np.array([CYCLING_PR2], np.float32)
    checked = dlgjk_jax.exact_check(robot, q)
    collides = np.asarray(dlgjk_jax.exact_collides(robot, q))
    differ = checked.collision != collides
    assert not (differ & checked.converged).any() and not (differ & collides).any()
    assert not collides.any()
    assert hull_judge(robot).collider_pair_distances(q[0]).min() > 0.1
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("DLGJK_NATIVE", "0")
        assert not np.asarray(dlgjk_jax.exact_collides(robot, q)).any()
