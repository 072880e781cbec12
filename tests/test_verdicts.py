"""`exact_collides`, verdicts only (check mode, stopping at a state's first colliding
arm pair): the verdicts of `exact_check` on both kernels, on uniform states and on both
sides of the contact boundary, and never "free" where coal (float64, our hulls) finds
contact; on four_arm, a whole URDF robot, and each with a scene."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.geometry.native_library import native_unavailable_reason
from dlgjk_jax.judges import hull_judge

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
    with pytest.MonkeyPatch.context() as patch:
        if native_unavailable_reason() is None:
            patch.setenv("DLGJK_NATIVE", "1")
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
