"""Forward kinematics against the paper's closed forms, Eq. (3) and Eq. (5)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.robots.kinematics import robot_frames

ATOL_M = 1e-12  # float64 closed forms


def _q(robot, **values):
    q = np.zeros(robot.n_joints)
    for key, v in values.items():
        arm, joint = key.split("_")
        q[robot.joint_index(arm, joint)] = v
    return q


@pytest.mark.parametrize("d1", [0.0, 0.23, 0.5])
def test_eq3_rf_first_link(robot, d1):
    frames = np.asarray(dlgjk_jax.forward_kinematics(robot, _q(robot, RF_lift=d1)))
    t01 = frames[robot.link_index("RF.T1")]
    eq3 = np.array([[0, 0, 1, 0], [1, 0, 0, 0.125], [0, 1, 0, d1 + 0.780], [0, 0, 0, 1]])
    np.testing.assert_allclose(t01, eq3, atol=ATOL_M)


@pytest.mark.parametrize("d1,theta2", [(0.0, 0.0), (0.31, 0.7), (0.5, -math.pi / 2), (0.1, 1.2)])
def test_eq5_translation(robot, d1, theta2):
    q = _q(robot, RF_lift=d1, RF_shoulder=theta2, LF_lift=d1, LF_shoulder=theta2)
    frames = np.asarray(dlgjk_jax.forward_kinematics(robot, q))
    rf = frames[robot.link_index("RF.T2"), :3, 3]
    # Eq. (5): [351, 346 sin(theta2) + 125, -346 cos(theta2) + d1 + 780] mm
    want = np.array(
        [0.351, 0.346 * math.sin(theta2) + 0.125, -0.346 * math.cos(theta2) + d1 + 0.780]
    )
    np.testing.assert_allclose(rf, want, atol=ATOL_M)
    # LF by the same algebra with a1 = -125 mm and theta2 + 90 deg (Table 2 as printed):
    lf = frames[robot.link_index("LF.T2"), :3, 3]
    want_lf = np.array(
        [0.351, -0.346 * math.sin(theta2) - 0.125, 0.346 * math.cos(theta2) + d1 + 0.780]
    )
    np.testing.assert_allclose(lf, want_lf, atol=ATOL_M)


def test_front_arms_point_up_and_down_at_zero(robot):
    """Table 2 as printed: at zero shoulder angle LF's upper arm points up, RF's down."""
    frames = np.asarray(dlgjk_jax.forward_kinematics(robot, _q(robot)))
    for arm, sign in (("LF", 1), ("RF", -1)):
        t1, t2 = robot.link_index(f"{arm}.T1"), robot.link_index(f"{arm}.T2")
        upper_arm = frames[t2, :3, 3] - frames[t1, :3, 3]
        assert np.sign(upper_arm[2]) == sign


def test_rotations_are_rigid(robot, rng):
    q = rng.uniform(robot.lower, robot.upper, (50, 16))
    rot = np.asarray(dlgjk_jax.forward_kinematics(robot, q))[..., :3, :3]
    eye = np.broadcast_to(np.eye(3), rot.shape)
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)


@pytest.mark.parametrize("batch", [(), (1,), (3, 2)])
def test_batch_shapes_match_single(robot, rng, batch):
    q = rng.uniform(robot.lower, robot.upper, batch + (16,))
    frames = dlgjk_jax.forward_kinematics(robot, q)
    assert frames.shape == batch + (20, 4, 4)
    flat = np.asarray(frames).reshape(-1, 20, 4, 4)
    for i, qi in enumerate(q.reshape(-1, 16)):
        one = jax.jit(lambda x: robot_frames(robot, x))(jnp.asarray(qi))
        np.testing.assert_allclose(flat[i], one, atol=1e-12)


def test_bad_shape(robot):
    with pytest.raises(ValueError, match=r"\(\.\.\., 16\)"):
        dlgjk_jax.forward_kinematics(robot, np.zeros(15))


LINK_POSE_ATOL_M = {np.float32: 2e-6, np.float64: 1e-12}  # rounding of ~10 composed frames


@pytest.mark.sanitize
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("robot_name", ["four_arm", "example:baxter"])
def test_native_link_poses_equal_the_closed_forms_and_link_frames(robot_name, dtype):
    """The native lowering of `link_poses` against Eq. (5) (four_arm's T2) and against
    `link_frames` on every link, with the robot's centre shift, under vmap."""
    from dlgjk_jax._src.geometry.native_library import native_available, native_unavailable_reason
    from dlgjk_jax._src.robots.kinematics import link_poses, robot_centre

    if not native_available():
        pytest.skip(native_unavailable_reason())
    robot = dlgjk_jax.load_robot(robot_name)
    q = np.random.default_rng(7).uniform(*robot.sample_range, (64, robot.n_joints))
    every = range(len(robot.links))
    shift = robot_centre(robot)
    runs = {}
    for backend in ("native", "jax"):
        fn = jax.jit(jax.vmap(lambda x, b=backend: link_poses(robot, x, every, shift=shift,
                                                              backend=b)))  # fmt: skip
        runs[backend] = [np.asarray(a) for a in fn(jnp.asarray(q, dtype))]
    for a, b in zip(runs["native"], runs["jax"], strict=True):
        np.testing.assert_allclose(a, b, atol=LINK_POSE_ATOL_M[dtype])
    if robot_name == "four_arm":  # Eq. (5), an independent closed form
        d1 = q[:, robot.joint_index("RF", "lift")]
        theta2 = q[:, robot.joint_index("RF", "shoulder")]
        want = np.stack([np.full_like(d1, 0.351), 0.346 * np.sin(theta2) + 0.125,
                         -0.346 * np.cos(theta2) + d1 + 0.780], -1)  # fmt: skip
        got = runs["native"][1][:, robot.link_index("RF.T2")] + shift
        np.testing.assert_allclose(got, want, atol=10 * LINK_POSE_ATOL_M[dtype] + 1e-12)
