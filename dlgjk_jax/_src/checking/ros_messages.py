"""ROS trajectory messages as plain data: the joint trajectory inside what
`yaml.safe_load` or `json.loads` gives for a message printed by `rostopic echo`,
`ros2 topic echo`, rosbridge or a bag-to-JSON tool.

Accepted, outermost first (each optional but the last):

- a rosbridge envelope `{op: publish, topic: ..., msg: MESSAGE}`;
- `moveit_msgs/DisplayTrajectory` `{trajectory: [ROBOT_TRAJECTORY]}` with exactly
  one entry (several are refused: their joint sets and clocks are separate), or a
  message holding one `trajectory: ROBOT_TRAJECTORY` mapping (an ExecuteTrajectory
  goal);
- `moveit_msgs/RobotTrajectory` `{joint_trajectory: JOINT_TRAJECTORY,
  multi_dof_joint_trajectory: ...}`, the multi-DOF part without points (floating and
  planar joints cannot be checked);
- `trajectory_msgs/JointTrajectory` `{joint_names: [...], points: [{positions: [...],
  time_from_start: ...}, ...]}`; `header`, `velocities`, `accelerations` and `effort`
  are ignored.

`time_from_start` is `{secs, nsecs}` (ROS 1), `{sec, nanosec}` (ROS 2) or a number of
seconds, on every point or on none. Times are finite, >= 0 and non-decreasing: equal
times are allowed, as MoveIt leaves every time at 0 on a path it has not
time-parameterized, while a time-parameterized one increases strictly. A message holds
at most `MAX_STATES` points and `MAX_VALUES` positions in all, counted before any point
is read (YAML aliases let a few bytes stand for many points). Knows no robot and no
file: errors are `ValueError("FIELD: problem")`, the caller adds the file, and every
value a message shows is cut short (`short_repr`).
"""

from __future__ import annotations

import functools
import math
import reprlib
from collections import Counter
from typing import NamedTuple

import numpy as np

NANOSECONDS = 10**9
"""Nanoseconds per second; a ROS duration's nanoseconds are in [0, NANOSECONDS)."""
DURATION_KEYS = ({"secs", "nsecs"}, {"sec", "nanosec"})
"""The keys of a ROS 1 and a ROS 2 duration."""
MAX_STATES = 1_000_000
"""The most states (points, CSV rows) a path file may hold: a longer path is refused
before its states are read."""
MAX_VALUES = 2**25
"""The most joint values (points times joint names, 33,554,432) a trajectory message
may hold: refused before any point is read."""
SHORT_REPR_CHARS = 40
"""Values shown in messages are cut to this many characters."""


class JointTrajectoryData(NamedTuple):
    """The joint trajectory of a message, as written."""

    joint_names: tuple[str, ...]
    """The message's joint names, unique, in its order."""
    positions: np.ndarray
    """(T, len(joint_names)) float64 finite joint values as written (ROS: SI units)."""
    time_from_start: np.ndarray | None
    """(T,) float64 seconds, finite, >= 0, non-decreasing; None when no point has one."""
    field: str
    """Where the JointTrajectory sits in the message (`""`, `"joint_trajectory"`,
    `"trajectory[0].joint_trajectory"`...), for messages naming fields."""
    start_state: dict[str, float] = {}
    """A DisplayTrajectory's `trajectory_start.joint_state` (moveit_msgs/RobotState):
    {joint name: position as written} of the robot when the trajectory starts; empty
    for other messages."""


def joint_trajectory(message) -> JointTrajectoryData:
    """The `trajectory_msgs/JointTrajectory` inside a message (see the module docstring).

    Args:
      message: a parsed YAML or JSON document.

    Raises:
      ValueError: `"FIELD: problem"`: not one of the messages above, a multi-DOF
        trajectory with points, several RobotTrajectory entries, a missing or mistyped
        field, no points, duplicate joint names, a point with more or fewer positions
        than joint names, a position that is not a finite number, or a time that is
        not a duration, negative, not finite, or before the time of the point before.
    """
    start = _start_state(message)
    msg, where = _unwrap(message)
    names = _joint_names(_get(msg, "joint_names", where), _join(where, "joint_names"))
    points = _get(msg, "points", where)
    at = _join(where, "points")
    if not isinstance(points, list):
        raise ValueError(f"{at}: {_kind(points)}, not a list of points")
    if not points:
        raise ValueError(f"{at}: no points: nothing to check")
    if len(points) > MAX_STATES:
        raise ValueError(
            f"{at}: {len(points):,} points, more than the {MAX_STATES:,} a path file may hold"
        )
    if len(points) * len(names) > MAX_VALUES:
        raise ValueError(
            f"{at}: {len(points):,} points of {len(names):,} joint names hold more than the "
            f"{MAX_VALUES:,} joint values a path file may hold"
        )
    positions = np.empty((len(points), len(names)))
    timed = isinstance(points[0], dict) and "time_from_start" in points[0]
    times = []
    for i, point in enumerate(points):
        here = f"{at}[{i}]"
        if not isinstance(point, dict):
            raise ValueError(f"{here}: {_kind(point)}, not a point (a mapping with positions)")
        positions[i] = _positions(_get(point, "positions", here), len(names), f"{here}.positions")
        if ("time_from_start" in point) != timed:
            raise ValueError(f"{here}.time_from_start: given on some points and not on others")
        if timed:
            times.append(_seconds(point["time_from_start"], f"{here}.time_from_start"))
        if len(times) > 1 and times[-1] < times[-2]:
            raise ValueError(
                f"{here}.time_from_start: {times[-1]:.12g} s is before the {times[-2]:.12g} s "
                f"of {at}[{i - 1}] (times must not decrease)"
            )
    return JointTrajectoryData(names, positions, np.array(times) if timed else None, where, start)


def _start_state(message) -> dict[str, float]:
    """{name: position} of a DisplayTrajectory's trajectory_start.joint_state (the
    rosbridge envelope looked through), {} where the message has none."""
    where = ""
    if isinstance(message, dict) and "msg" in message and "op" in message:
        message, where = message["msg"], "msg"
    if not isinstance(message, dict) or message.get("trajectory_start") is None:
        return {}
    at = _join(where, "trajectory_start")
    state = _mapping(message["trajectory_start"], at).get("joint_state")
    if state is None:
        return {}
    at = _join(at, "joint_state")
    state = _mapping(state, at)
    names = _joint_names(state.get("name", []), _join(at, "name"))
    positions = state.get("position", [])
    if not names and positions in ([], None):
        return {}
    values = _positions(positions, len(names), _join(at, "position"))
    return dict(zip(names, values, strict=True))


def _unwrap(message) -> tuple[dict, str]:
    """(the JointTrajectory mapping, its field) of a message."""
    where = ""
    if not isinstance(message, dict):
        raise ValueError(
            f"top level: {_kind(message)}, not a message (a mapping such as "
            f"{{joint_names: [...], points: [...]}})"
        )
    if "msg" in message and "op" in message:  # rosbridge
        message, where = _mapping(message["msg"], "msg"), "msg"
    if "trajectory" in message and not ({"joint_names", "points"} & message.keys()):
        trajectory, at = message["trajectory"], _join(where, "trajectory")
        if isinstance(trajectory, list):
            if len(trajectory) != 1:
                raise ValueError(
                    f"{at}: {len(trajectory)} RobotTrajectory entries; one can be checked "
                    f"at a time (save each on its own)"
                )
            trajectory, at = trajectory[0], f"{at}[0]"
        message, where = _mapping(trajectory, at), at
    if "joint_trajectory" in message:
        multi = message.get("multi_dof_joint_trajectory")
        if multi is not None:
            at = _join(where, "multi_dof_joint_trajectory")
            points = _mapping(multi, at).get("points", [])
            if not isinstance(points, list) or points:
                raise ValueError(
                    f"{at}.points: a multi-DOF trajectory (floating or planar joints) "
                    f"cannot be checked; only joint_trajectory can"
                )
        where = _join(where, "joint_trajectory")
        message = _mapping(message["joint_trajectory"], where)
    elif not ({"joint_names", "points"} & message.keys()):
        keys = ", ".join(_cut(k) for k in sorted(map(str, message))[:6]) or "none"
        raise ValueError(
            f"{where or 'top level'}: none of joint_names, points, joint_trajectory or "
            f"trajectory (fields: {keys}): not a JointTrajectory, RobotTrajectory or "
            f"DisplayTrajectory"
        )
    return message, where


def _joint_names(names, where) -> tuple[str, ...]:
    if not isinstance(names, list):
        raise ValueError(f"{where}: {_kind(names)}, not a list of joint names")
    for i, name in enumerate(names):
        if not isinstance(name, str) or not name:
            raise ValueError(
                f"{where}[{i}]: {short_repr(name)} is not a joint name (a non-empty string)"
            )
    twice = sorted(n for n, count in Counter(names).items() if count > 1)
    if twice:
        raise ValueError(f"{where}: {short_list(twice)} appear more than once")
    return tuple(names)


def _positions(values, n_names: int, where) -> list[float]:
    if not isinstance(values, list):
        raise ValueError(f"{where}: {_kind(values)}, not a list of numbers")
    if len(values) != n_names:
        raise ValueError(f"{where}: {len(values)} values where joint_names has {n_names}")
    return [_number(v, f"{where}[{k}]") for k, v in enumerate(values)]


def _seconds(value, where) -> float:
    """Seconds of a ROS 1 / ROS 2 duration or a number of seconds: finite, >= 0."""
    if isinstance(value, dict):
        keys = set(value)
        if keys not in DURATION_KEYS:
            raise ValueError(
                f"{where}: fields {short_list(sorted(map(str, keys)))}, neither secs "
                f"and nsecs (ROS 1) nor sec and nanosec (ROS 2)"
            )
        whole, nano = sorted(keys, key=len)  # secs/nsecs, sec/nanosec
        for key in (whole, nano):
            if not isinstance(value[key], int) or isinstance(value[key], bool):
                raise ValueError(f"{where}.{key}: {short_repr(value[key])} is not an integer")
        if not 0 <= value[nano] < NANOSECONDS:
            raise ValueError(
                f"{where}.{nano}: {short_repr(value[nano])} is not in [0, {NANOSECONDS})"
            )
        seconds = _number(value[whole], f"{where}.{whole}") + value[nano] / NANOSECONDS
    else:
        seconds = _number(value, where)
    if seconds < 0:
        raise ValueError(f"{where}: {seconds:.12g} s is negative")
    return seconds


def _number(value, where) -> float:
    """A finite real number (not a bool, not a string)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: {short_repr(value)} is not a number")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise ValueError(f"{where}: {short_repr(value)} is not a finite number")
    return number


def _get(mapping: dict, key: str, where: str):
    if key not in mapping:
        raise ValueError(f"{_join(where, key)}: missing")
    return mapping[key]


def _mapping(value, where) -> dict:
    if not isinstance(value, dict):
        raise ValueError(f"{where}: {_kind(value)}, not a mapping")
    return value


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _kind(value) -> str:
    """A short description of a parsed value for messages: `a list`, `the number 3`."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "empty (null)"
    return f"{type(value).__name__} {short_repr(value)}"


def short_repr(value) -> str:
    """repr(value) cut to about `SHORT_REPR_CHARS` characters, in time and memory
    bounded whatever the value (`reprlib`: a few items of a few levels, so a YAML alias
    bomb or a recursive list is never written out whole)."""
    return _cut(_short_reprlib().repr(value))


def short_list(items: list, shown: int = 4) -> str:
    """`['a', 'b'] and 3 more`: the first `shown` items, each `short_repr`."""
    more = f" and {len(items) - shown:,} more" if len(items) > shown else ""
    return "[" + ", ".join(map(short_repr, items[:shown])) + "]" + more


@functools.lru_cache(maxsize=None)
def _short_reprlib() -> reprlib.Repr:
    short = reprlib.Repr()  # Python 3.11's takes no keywords
    for kind in ("tuple", "list", "array", "dict", "set", "frozenset", "deque"):
        setattr(short, f"max{kind}", 4)
    short.maxlevel = 2
    short.maxstring = short.maxlong = short.maxother = SHORT_REPR_CHARS
    return short


def _cut(text: str) -> str:
    return text if len(text) <= SHORT_REPR_CHARS else text[: SHORT_REPR_CHARS - 3] + "..."
