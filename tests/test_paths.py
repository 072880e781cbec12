"""Path checks: the segment motion bound against forward kinematics, and segment mode
catching a collision between two free states."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking import paths
from dlgjk_jax._src.robots.kinematics import motion_bounds


def collider_points(robot, q):
    """(n_colliders, n_points, 3) world vertices by forward kinematics (reference)."""
    frames = np.asarray(dlgjk_jax.forward_kinematics(robot, np.asarray(q, np.float64)))
    out = []
    for c in robot.colliders:
        t = frames[c.link]
        out.append(c.points @ t[:3, :3].T + t[:3, 3])
    return out


def test_motion_bound_holds_along_segments(robot, rng):
    rho = motion_bounds(robot)
    for _ in range(20):
        q0 = rng.uniform(robot.lower, robot.upper)
        q1 = np.clip(q0 + rng.normal(scale=0.05, size=q0.shape), robot.lower, robot.upper)
        bound = np.abs(q1 - q0) * rho
        per_arm = bound.reshape(robot.n_arms, -1).sum(1)
        start = collider_points(robot, q0)
        for t in np.linspace(0, 1, 25):
            now = collider_points(robot, q0 + t * (q1 - q0))
            for c, p0, p in zip(robot.colliders, start, now, strict=True):
                moved = np.linalg.norm(p - p0, axis=1).max()
                assert moved <= per_arm[robot.arm_index(c.arm)] * t + 1e-9


@pytest.mark.slow
def test_segment_mode_catches_a_collision_between_free_states(robot, rng):
    q = rng.uniform(robot.lower, robot.upper, (4000, robot.n_joints)).astype(np.float32)
    q0, q1 = q[:2000], q[2000:]
    mid = ((q0.astype(np.float64) + q1) / 2).astype(np.float32)
    r0, r1, rm = (dlgjk_jax.exact_check(robot, x).collision for x in (q0, q1, mid))
    i = int(np.flatnonzero(~r0 & ~r1 & rm)[0])  # both ends free, the middle collides
    path = np.stack([q0[i], q1[i]])
    states = paths.check_path(robot, path)
    assert not states.collision.any() and states.first_collision == -1
    seg = paths.check_path(robot, path, segments=True, resolution=1e-2)
    assert not seg.segment_certified[0] and seg.uncertified and seg.uncertified[0][0] == 0


def test_smooth_free_path_is_certified(robot, rng):
    q = rng.uniform(robot.lower, robot.upper, (2000, robot.n_joints)).astype(np.float32)
    clear = dlgjk_jax.exact_check(robot, q).distance
    start = q[int(np.argmax(clear))]  # the most clear of 2000 random states
    end = np.clip(start + rng.uniform(-0.1, 0.1, start.shape), robot.lower, robot.upper)
    t = np.linspace(0, 1, 60)[:, None]
    path = (start + t * (end - start)).astype(np.float32)
    res = paths.check_path(robot, path, segments=True)
    assert not res.collision.any()
    assert res.segment_certified.all() and res.uncertified == []
    assert (res.gjk_calls == 60).all()
