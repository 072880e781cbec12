"""The one limit rule: every checker accepts and refuses the same joint values.

`exact_check`, `DLGJK.check`, `Guard.allow` and `check_statistical` take their limits
from `checking.limits` (limits +/- `LIMIT_TOLERANCE`, continuous joints wrapped); a
value 1e-8 beyond a limit is inside the tolerance for all of them, 1e-6 beyond is out
for all of them."""

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking.limits import LIMIT_TOLERANCE, robot_home
from dlgjk_jax._src.learning import sampled
from dlgjk_jax._src.learning.dlnet import TrainConfig

from .robot_files import ARMS

INSIDE, OUTSIDE = 1e-8, 1e-6  # beyond a limit: within / beyond the tolerance
TINY = TrainConfig(hidden=(8, 8), epochs=1, batch_size=256)


@pytest.fixture(scope="module")
def checkers(robot):
    model = sampled.fit_sampled_model(
        robot, "LF-RF", train_states=2000, calibrate_states=2000, holdout_states=1000,
        cfg=TINY, progress=False,
    )  # fmt: skip
    return dlgjk_jax.DLGJK.pretrained(robot), dlgjk_jax.Guard.pretrained(robot), model


def _accepts(robot, checkers, q):
    """{checker: True if it accepts q (no ValueError)} for one (16,) float64 state."""
    cascade, guard, model = checkers
    calls = {
        "exact_check": lambda: dlgjk_jax.exact_check(robot, q),
        "DLGJK.check": lambda: cascade.check(q[None]),
        "Guard.allow": lambda: guard.allow(q),
        "check_statistical": lambda: dlgjk_jax.check_statistical(robot, [model], q[None]),
    }
    out = {}
    for name, call in calls.items():
        try:
            call()
            out[name] = True
        except ValueError:
            out[name] = False
    return out


@pytest.mark.slow
def test_checkers_agree_at_the_limits(robot, checkers):
    assert INSIDE < LIMIT_TOLERANCE < OUTSIDE
    for joint in ("LF.lift", "RF.shoulder", "LS.wrist"):
        j = robot.joint_names.index(joint)
        for side, sign in (("lower", -1.0), ("upper", 1.0)):
            for beyond, want in ((INSIDE, True), (OUTSIDE, False)):
                q = robot_home(robot, np.float64)
                q[j] = getattr(robot, side)[j] + sign * beyond
                got = _accepts(robot, checkers, q)
                assert got == dict.fromkeys(got, want), (joint, side, beyond, got)
                if not want:  # refused states are collisions under on_invalid="collision"
                    assert dlgjk_jax.exact_check(robot, q, on_invalid="collision").collision
                    assert not checkers[1].allow(q, on_invalid="collision")


def test_a_robot_with_continuous_joints_has_a_finite_home(twin):
    pytest.importorskip("yourdfpy", reason="yourdfpy is in the 'test' extra")
    robot = dlgjk_jax.load_robot(twin, arms=ARMS)
    assert "continuous" in robot.joint_types and not np.isfinite(robot.upper).all()
    home = robot_home(robot)
    assert np.isfinite(home).all()
    assert dlgjk_jax.exact_check(robot, home).collision.shape == ()  # valid: no ValueError
