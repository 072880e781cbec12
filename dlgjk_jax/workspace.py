"""Reduced coordinates of a dual-manipulator system (paper section 4.2.1).

The paper observes that for LF-RF only the difference of the two lift values
matters (its Fig. 11): two arms lifted by the same height keep their relative
pose. A pair's state is then `[Hvalue, shoulder_a, shoulder_b]` with
`Hvalue = lift_a - lift_b` (metres; shoulders in radians). The property holds when
both lift axes are parallel and no other collider moves with the lifts; it is
verified by test for the three pairs of `four_arm`, not assumed.
"""

from __future__ import annotations

import numpy as np

from .robot import Robot

REDUCED_NAMES = ("Hvalue", "shoulder_a", "shoulder_b")


def pair_joints(robot: Robot, pair) -> tuple[int, int, int, int]:
    """Indices of `[lift_a, shoulder_a, lift_b, shoulder_b]` in the joint vector."""
    arm_a, arm_b = robot.pairs[robot.pair_index(pair)]
    return (
        robot.joint_index(arm_a, "lift"),
        robot.joint_index(arm_a, "shoulder"),
        robot.joint_index(arm_b, "lift"),
        robot.joint_index(arm_b, "shoulder"),
    )


def reduced_coordinates(robot: Robot, pair, q) -> np.ndarray:
    """The paper's DL-Train coordinates of an arm pair.

    Args:
      robot: the robot.
      pair: arm pair, `("LF", "RF")` or `"LF-RF"`.
      q: (..., n_joints) joint values, SI units.

    Returns:
      (..., 3) `[Hvalue (m), shoulder_a (rad), shoulder_b (rad)]`.
    """
    q = np.asarray(q)
    la, sa, lb, sb = pair_joints(robot, pair)
    return np.stack([q[..., la] - q[..., lb], q[..., sa], q[..., sb]], axis=-1)


def configuration_from_reduced(robot: Robot, pair, reduced, *, rest=None) -> np.ndarray:
    """A full configuration with the given reduced coordinates.

    The lower of the two lifts sits at its lower limit, the other `Hvalue` from it;
    all other joints take their values from `rest`.

    Args:
      robot: the robot.
      pair: arm pair.
      reduced: (..., 3) `[Hvalue (m), shoulder_a (rad), shoulder_b (rad)]`.
      rest: (n_joints,) values of the other joints (default: mid-range).

    Returns:
      (..., n_joints) joint values, SI units.
    """
    reduced = np.asarray(reduced)
    la, sa, lb, sb = pair_joints(robot, pair)
    rest = (robot.lower + robot.upper) / 2 if rest is None else np.asarray(rest)
    q = np.broadcast_to(rest, reduced.shape[:-1] + (robot.n_joints,)).astype(reduced.dtype)
    q = q.copy()
    h = reduced[..., 0]
    q[..., lb] = np.maximum(robot.lower[lb], robot.lower[la] - h)
    q[..., la] = q[..., lb] + h
    q[..., sa] = reduced[..., 1]
    q[..., sb] = reduced[..., 2]
    return q
