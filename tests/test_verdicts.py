"""`exact_collides`, verdicts only (check mode, stopping at a state's first colliding
arm pair): the verdicts of `exact_check` on both kernels, and never "free" where coal
(float64, our hulls) finds contact; on four_arm, a whole URDF robot and one with a
scene."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax.judges import hull_judge

pytest.importorskip("coal")


@pytest.mark.parametrize(
    "robot_name, kernel",
    [("four_arm", "native"), ("four_arm", "jax"), ("example:baxter", "native")],
    indirect=["kernel"],
)
def test_verdicts_equal_exact_check_and_coal(robot_name, kernel, tmp_path):
    scene = tmp_path / "table.yaml"
    scene.write_text("objects:\n  - {name: table, box: [0.9, 1.6, 0.05], frame: base, "
                     "pose: {xyz: [0.85, 0, -0.18]}}\n")  # fmt: skip
    robots = [dlgjk_jax.load_robot(robot_name)]
    if kernel == "native":  # the pure-JAX path is exact_check's own kernel: one robot there
        robots.append(dlgjk_jax.load_robot(robot_name, scene=scene))
    for robot in robots:
        lower, upper = robot.sample_range
        q = np.random.default_rng(3).uniform(lower, upper, (300, robot.n_joints))
        q = q.astype(np.float32)
        got = dlgjk_jax.exact_collides(robot, q)
        np.testing.assert_array_equal(got, dlgjk_jax.exact_check(robot, q).collision)
        assert got.shape == (300,) and got.any() and (~got).any()
        judge = hull_judge(robot)
        hit = np.array([judge.collider_pair_distances(x).min() <= 0 for x in q[:100]])
        assert not (hit & ~got[:100]).any(), "a false 'free'"


def test_batch_shapes_and_invalid_states():
    robot = dlgjk_jax.load_robot("four_arm")
    q = np.random.default_rng(5).uniform(robot.lower, robot.upper, (2, 3, 16))
    assert dlgjk_jax.exact_collides(robot, q).shape == (2, 3)
    q[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="invalid joint value"):
        dlgjk_jax.exact_collides(robot, q)
    assert dlgjk_jax.exact_collides(robot, q, on_invalid="collision")[0, 0]
