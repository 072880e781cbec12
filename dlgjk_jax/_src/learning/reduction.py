"""Reduced coordinates of a dual-manipulator system (paper section 4.2.1).

The paper observes that for LF-RF only the difference of the two lift values
matters (its Fig. 11): two arms lifted by the same height keep their relative
pose. A pair's state is then `[Hvalue, shoulder_a, shoulder_b]` with
`Hvalue = lift_a - lift_b` (metres; shoulders in radians). The property holds when
both lifts slide along the same direction and only the lifts and shoulders move the
pair's colliders: `check_reducible` decides it from the kinematic tree for every
pair that uses the reduction, and `check_reduction` also samples it before a
dataset is built.
"""

from __future__ import annotations

import functools

import numpy as np

from ..checking.limits import robot_home
from ..robots.types import Robot


class ReductionError(ValueError):
    """The DL-Train reduction to `[Hvalue, shoulder_a, shoulder_b]` does not hold."""


@functools.lru_cache(maxsize=None)
def pair_joints(robot: Robot, pair) -> tuple[int, int, int, int]:
    """Indices of `[lift_a, shoulder_a, lift_b, shoulder_b]` in the joint vector.

    Every use of the reduced coordinates goes through here, so the reduction's
    structural conditions (`check_reducible`) are checked here, once per pair.

    Raises:
      KeyError: no such pair, or an arm without `lift` or `shoulder` joint.
      ReductionError: the kinematic tree does not allow the reduction.
    """
    arm_a, arm_b = robot.pairs[robot.pair_index(pair)]
    joints = (
        robot.joint_index(arm_a, "lift"),
        robot.joint_index(arm_a, "shoulder"),
        robot.joint_index(arm_b, "lift"),
        robot.joint_index(arm_b, "shoulder"),
    )
    check_reducible(robot, (arm_a, arm_b), joints)
    return joints


def check_reducible(robot: Robot, pair: tuple[str, str], joints) -> None:
    """Decide from the kinematic tree that `[Hvalue, shoulder_a, shoulder_b]` determines
    the pair's relative pose (paper section 4.2.1, Fig. 11), for every configuration.

    The conditions: the colliders of each arm move with exactly its lift and its
    shoulder (no joint before the lift, none after the shoulder); the lift is
    prismatic and comes before the shoulder on the way from the base; the shoulder is
    revolute; neither is scaled or offset (mimic); and the two lifts slide along the
    same base-frame direction. Lifting both arms by h then translates every collider
    of the pair by the same vector, which keeps all distances: only the difference
    of the lifts matters. Sampling (`check_reduction`) cannot show this: a joint held
    still in the sample is invisible to it.

    Args:
      pair: (arm_a, arm_b).
      joints: `[lift_a, shoulder_a, lift_b, shoulder_b]` joint indices.

    Raises:
      ReductionError: a condition fails; the message names the arm and the joint.
    """
    moving = robot.arm_joints()
    directions = []
    for arm, lift, shoulder in ((pair[0], joints[0], joints[1]), (pair[1], joints[2], joints[3])):
        where = f"{robot.source}: arm pair {'-'.join(pair)}, arm {arm}"
        moved = set(np.flatnonzero(moving[robot.arm_index(arm)]).tolist())
        extra = sorted(moved - {lift, shoulder})
        if extra or moved != {lift, shoulder}:
            names = [robot.joint_names[j] for j in extra] or ["(lift or shoulder moves none)"]
            raise ReductionError(
                f"{where}: its colliders move with {names}, not with the lift and the shoulder "
                f"alone: the DL-Train reduction [Hvalue, shoulder_a, shoulder_b] does not hold"
            )
        if robot.joint_types[lift] != "prismatic" or robot.joint_types[shoulder] != "revolute":
            raise ReductionError(
                f"{where}: the reduction needs a prismatic lift and a revolute shoulder, got "
                f"{robot.joint_types[lift]} {robot.joint_names[lift]} and "
                f"{robot.joint_types[shoulder]} {robot.joint_names[shoulder]}"
            )
        for i, link in enumerate(robot.links):
            if link.joint in (lift, shoulder) and (link.scale != 1.0 or link.offset != 0.0):
                raise ReductionError(f"{where}: link {link.name} follows a scaled (mimic) joint")
            if link.joint == shoulder and not _has_ancestor_joint(robot, i, lift):
                raise ReductionError(
                    f"{where}: the shoulder {robot.joint_names[shoulder]} is not carried by "
                    f"the lift {robot.joint_names[lift]}: the lift direction would turn with it"
                )
        directions.append(_lift_direction(robot, lift))
    if not np.allclose(directions[0], directions[1], atol=1e-9):
        raise ReductionError(
            f"{robot.source}: arm pair {'-'.join(pair)}: the lifts are not parallel: they "
            f"slide along the base-frame directions {np.round(directions[0], 9).tolist()} and "
            f"{np.round(directions[1], 9).tolist()}: their difference is not a relative pose"
        )


def _has_ancestor_joint(robot: Robot, link: int, joint: int) -> bool:
    """Whether a strict ancestor of link `link` is moved by joint `joint`."""
    parent = robot.links[link].parent
    while parent >= 0:
        if robot.links[parent].joint == joint:
            return True
        parent = robot.links[parent].parent
    return False


def _lift_direction(robot: Robot, lift: int) -> np.ndarray:
    """(3,) base-frame unit direction of a prismatic joint whose ancestors are fixed."""
    link = next(i for i, lk in enumerate(robot.links) if lk.joint == lift)
    chain, i = [], robot.links[link].parent
    while i >= 0:
        chain.append(robot.links[i])
        i = robot.links[i].parent
    frame = np.eye(4)
    for lk in reversed(chain):  # no joint moves them (checked by the caller)
        frame = frame @ lk.origin @ (np.eye(4) if lk.post is None else lk.post)
    frame = frame @ robot.links[link].origin
    direction = frame[:3, :3] @ robot.links[link].axis
    return direction / np.linalg.norm(direction)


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
    rest = robot_home(robot, np.float64) if rest is None else np.asarray(rest)
    q = np.broadcast_to(rest, reduced.shape[:-1] + (robot.n_joints,)).astype(reduced.dtype)
    q = q.copy()
    h = reduced[..., 0]
    q[..., lb] = np.maximum(robot.lower[lb], robot.lower[la] - h)
    q[..., la] = q[..., lb] + h
    q[..., sa] = reduced[..., 1]
    q[..., sb] = reduced[..., 2]
    return q


# ---------------------------------------------------------------------------
# Motor-step grids (paper Table 1 and section 4.2.1)
# ---------------------------------------------------------------------------
