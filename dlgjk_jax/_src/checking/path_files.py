"""Planned-path files, read into SI joint values in the robot's joint order.

`read_path_file` picks the reader by the file's suffix:

- `.csv`: `read_path_csv`, a header of joint names and one row per state (SI units, or
  mm and degrees with `motor_units`); no time stamps.
- `.yaml`, `.yml`, `.json`: `read_trajectory`, a ROS trajectory message
  (`ros_messages`: trajectory_msgs/JointTrajectory, moveit_msgs/RobotTrajectory or
  DisplayTrajectory, as `rostopic echo`, `ros2 topic echo` or rosbridge print them;
  one YAML document), always in SI units, with each state's `time_from_start`.

Both map the file's joint names to `robot.joint_names` by one rule (`_joint_columns`):
names the robot lacks (a gripper, a torso joint outside the checked arms, a mimic
joint: a joint that follows another is never a robot joint, so never required) are
ignored and listed; a robot joint the file lacks takes, in this order, its `fixed`
value (SI units, `--fixed NAME=VALUE`, or `NAME=home`), its value in the file's start
state (a MoveIt DisplayTrajectory's `trajectory_start.joint_state`), or its home
value (`--fixed home`: `limits.robot_home`, mid-range), the same for every state, and
is an error otherwise; pinning a joint the file gives is an error. Every error is a
one-line `ValueError` naming the file and the field or line, and its values are cut
short (`ros_messages.short_repr`).
`save_trajectory` writes a path as a ROS 2 JointTrajectory file.

Bounds, each refused in one line before the work it would cost: a file over
`documents.MAX_FILE_BYTES` (before parsing); over `ros_messages.MAX_STATES` states (CSV
rows, ROS points) or, ROS, `ros_messages.MAX_VALUES` joint values; YAML aliases
(`*name`) repeating more than `documents.MAX_ALIAS_NODES` nodes, or an alias inside the
node it names (both counted on the parsed node graph, before any Python object is
built); duplicate keys (`documents.parse_document`).
"""

from __future__ import annotations

import array
import math
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from ..files import atomic_write
from ..robots.types import Robot
from .documents import parse_document, read_text
from .limits import robot_home
from .ros_messages import MAX_STATES, joint_trajectory, short_list, short_repr

MOTOR_UNITS_SI_LOOKALIKE = (1.0, np.pi)
"""With `--motor-units`, a path whose every prismatic value is within 1 (mm) and every
revolute value within pi (degrees) in magnitude is refused as an SI file read in the
wrong units (metres and radians read as mm and degrees shrink every motion to ~0)."""
FORMATS = {".csv": "csv", ".yaml": "yaml", ".yml": "yaml", ".json": "json"}
"""Path file suffix (any case) -> format."""


class Trajectory(NamedTuple):
    """A planned path read from a file."""

    positions: np.ndarray
    """(T, n_joints) float64 joint values in `joint_names` order, SI units."""
    time_from_start: np.ndarray | None
    """(T,) float64 seconds of each state, non-decreasing; None for a CSV file."""
    joint_names: tuple[str, ...]
    """`robot.joint_names`: the columns of `positions`."""
    ignored_joints: tuple[str, ...] = ()
    """Names (CSV: columns) in the file that are not joints of the robot, file order."""
    points_field: str | None = None
    """ROS files: the field of the points (`points`, `joint_trajectory.points`, ...);
    None for a CSV file."""
    pinned: dict[str, str] | None = None
    """{robot joint the file lacks: where its value came from, `"--fixed"`,
    `"trajectory_start"` or `"home"`}."""

    def time_at(self, state: int, fraction: float = 0.0) -> float | None:
        """Seconds at `fraction` in [0, 1] of the way from state `state` to the next
        (linear between the two time stamps); None without time stamps."""
        if self.time_from_start is None:
            return None
        t0 = float(self.time_from_start[state])
        if fraction == 0.0:
            return t0
        return t0 + fraction * (float(self.time_from_start[state + 1]) - t0)

    def state_field(self, state: int) -> str:
        """Where state `state` is in its file, for messages: `line 4` (CSV: the header
        is line 1) or `points[2]` (ROS)."""
        if self.points_field is None:
            return f"line {state + 2}"
        return f"{self.points_field}[{state}]"


def path_format(path) -> str:
    """`"csv"`, `"yaml"` or `"json"` from the file's suffix.

    Raises:
      ValueError: any other suffix.
    """
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix not in FORMATS:
        raise ValueError(
            f"{path}: suffix {suffix or '(none)'!r} is not a path file's: .csv (joint table) "
            f"or .yaml, .yml, .json (ROS JointTrajectory / RobotTrajectory)"
        )
    return FORMATS[suffix]


def read_path_file(
    robot: Robot, path, *, motor_units: bool = False, fixed: Mapping[str, float] | None = None
) -> Trajectory:
    """The path in a CSV or ROS trajectory file, chosen by its suffix (module docstring).

    Args:
      robot: the robot.
      path: a `.csv`, `.yaml`, `.yml` or `.json` file.
      motor_units: CSV only: prismatic joints in mm, revolute in degrees.
      fixed: {robot joint name: value, SI units} for joints the file lacks.

    Raises:
      ValueError: an unknown suffix, `motor_units` with a ROS file, or what
        `read_path_csv` and `read_trajectory` raise.
    """
    kind = path_format(path)
    if kind == "csv":
        return _read_csv(robot, path, motor_units=motor_units, fixed=fixed)
    if motor_units:
        raise ValueError(
            f"{path}: --motor-units is for CSV files; ROS trajectories are always in SI units "
            f"(metres, radians)"
        )
    return read_trajectory(robot, path, fixed=fixed)


def read_trajectory(robot: Robot, path, *, fixed: Mapping[str, float] | None = None) -> Trajectory:
    """A ROS trajectory message from a YAML or JSON file (`ros_messages` for the
    messages accepted).

    Args:
      robot: the robot.
      path: a `.json` file, or a `.yaml`/`.yml` file of one YAML document (a trailing
        `---`, as `rostopic echo` prints, is fine).
      fixed: {robot joint name: value, SI units} for joints the file lacks.

    Raises:
      ValueError: not UTF-8/UTF-16 text, larger than `MAX_FILE_BYTES`, not YAML/JSON,
        several YAML documents, not a trajectory message (`ros_messages.joint_trajectory`),
        a robot joint missing and not fixed, or a bad `fixed`; names file and field.
    """
    document = parse_document(path, read_text(path, "file"), path_format(path))
    try:
        message = joint_trajectory(document)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    columns, ignored, pinned = _joint_columns(
        robot,
        message.joint_names,
        fixed,
        path,
        f"{message.field}.joint_names" if message.field else "joint_names",
        start=message.start_state,
    )
    return Trajectory(
        _assemble(robot, message.positions, columns),
        message.time_from_start,
        robot.joint_names,
        ignored,
        f"{message.field}.points" if message.field else "points",
        pinned,
    )


def read_path_csv(
    robot: Robot, path, *, motor_units: bool = False, fixed: Mapping[str, float] | None = None
) -> np.ndarray:
    """(T, n_joints) SI joint values from a CSV file.

    The header names the robot's joints once each (any order; other columns are
    ignored; a joint in `fixed` is not a column); each further line is one state with
    one cell per header column.

    Args:
      robot: the robot.
      path: the CSV file: UTF-8 (a byte-order mark allowed), or UTF-16 with its
        byte-order mark (as some spreadsheet programs write).
      motor_units: prismatic joints in mm, revolute in degrees (else SI).
      fixed: {robot joint name: value, SI units (also with `motor_units`)}.

    Raises:
      ValueError: the file has no states or more than `ros_messages.MAX_STATES`, a
        column twice, a joint missing, a line with more or fewer cells than the header,
        a cell that is not a number, or (motor units) values that look like SI; the
        message names file and line.
    """
    return _read_csv(robot, path, motor_units=motor_units, fixed=fixed).positions


HOME = "home"
"""`--fixed home` (every robot joint the file lacks at its home value) and
`--fixed NAME=home` (that joint): `limits.robot_home`, mid-range of the limits."""


def parse_fixed(items: Sequence[str] | None, path) -> dict[str, float | str]:
    """{name: value} from `--fixed NAME=VALUE` items (the names are checked against
    the robot and the file by the reader); `NAME=home` gives the value `HOME`, and the
    item `home` the entry {HOME: HOME}.

    Raises:
      ValueError: an item without `=` or a name (other than `home`), a value that is
        not a finite number or `home`, or a name given twice; names the file and the
        item.
    """
    fixed: dict[str, float | str] = {}
    for item in items or ():
        if item.strip() == HOME:
            if HOME in fixed:
                raise ValueError(f"{path}: --fixed home: given twice")
            fixed[HOME] = HOME
            continue
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise ValueError(
                f"{path}: --fixed {item!r}: expected NAME=VALUE (SI units), NAME=home or home"
            )
        if name in fixed:
            raise ValueError(f"{path}: --fixed {name}: given twice")
        if text.strip() == HOME:
            fixed[name] = HOME
            continue
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"{path}: --fixed {item!r}: {text!r} is not a number") from None
        if not math.isfinite(value):
            raise ValueError(f"{path}: --fixed {item!r}: {text!r} is not a finite number")
        fixed[name] = value
    return fixed


def _read_csv(robot, path, *, motor_units, fixed) -> Trajectory:
    rows = _csv_rows(path, read_text(path, "CSV"))
    first = next(rows, None)
    if first is None:
        raise ValueError(f"{path}: empty file")
    header = [h.strip() for h in first]
    twice = sorted(h for h, count in Counter(header).items() if count > 1)
    if twice:
        raise ValueError(f"{path}: line 1: column(s) {short_list(twice)} appear more than once")
    columns, ignored, pinned = _joint_columns(robot, header, fixed, path, "header")
    given = [k for k, c in enumerate(columns) if isinstance(c, int)]
    cells = [columns[k] for k in given]
    values = array.array("d")  # (T * len(given),) row by row: no list of T rows of text
    states = 0
    for r, row in enumerate(rows, start=2):
        if states == MAX_STATES:
            raise ValueError(
                f"{path}: line {r}: more than {MAX_STATES:,} states, the most a path file may hold"
            )
        if len(row) != len(header):
            raise ValueError(
                f"{path}: line {r}: {len(row)} cells where the header has {len(header)}"
            )
        try:
            values.extend([float(row[c]) for c in cells])
        except ValueError as err:
            raise ValueError(f"{path}: line {r}: not a number in every joint column") from err
        states += 1
    if states == 0:
        raise ValueError(f"{path}: no states (a header and no rows): nothing to check")
    q = np.empty((states, robot.n_joints))
    q[:, given] = np.frombuffer(values, np.float64).reshape(states, len(given))
    if motor_units and given:
        q[:, given] = _from_motor_units(robot.is_prismatic.reshape(-1)[given], q[:, given], path)
    for k, c in enumerate(columns):
        if not isinstance(c, int):
            q[:, k] = c  # --fixed, SI
    return Trajectory(q, None, robot.joint_names, ignored, None, pinned)


def _csv_rows(path, text: str):
    """The rows of a CSV text (lists of cells), trailing blank lines dropped; a blank
    line before a row is an empty row. A row the csv module refuses (a cell over its
    field size limit) is a `ValueError` naming the file and line."""
    import csv
    import io

    reader = csv.reader(io.StringIO(text, newline=""))
    blank = 0
    try:
        for row in reader:
            if not row:
                blank += 1
                continue
            for _ in range(blank):
                yield []
            blank = 0
            yield row
    except csv.Error as err:
        raise ValueError(f"{path}: line {reader.line_num}: not CSV: {err}") from None


def _from_motor_units(prismatic: np.ndarray, values: np.ndarray, path) -> np.ndarray:
    """(T, k) SI values from mm (prismatic) and degrees; refuses SI lookalikes."""
    lin, ang = MOTOR_UNITS_SI_LOOKALIKE
    if np.all(np.abs(values[:, prismatic]) <= lin) and np.all(np.abs(values[:, ~prismatic]) <= ang):
        raise ValueError(
            f"{path}: --motor-units, but every value looks like SI (lifts within "
            f"{lin:g} mm, angles within {ang:.4g} degrees): a metres-and-radians file "
            f"read as mm and degrees; drop --motor-units for SI files"
        )
    return np.where(prismatic, values / 1000, np.radians(values))


def _joint_columns(
    robot: Robot, names, fixed, path, field: str, *, start: Mapping[str, float] | None = None
) -> tuple[list, tuple[str, ...], dict[str, str]]:
    """The one joint mapping rule (module docstring).

    Args:
      names: the file's joint names (CSV: header cells), unique.
      fixed: {robot joint name: SI value or `HOME`}, with {HOME: HOME} for
        `--fixed home`, or None.
      field: where the names are, for messages (`header`, `joint_names`).
      start: {joint name: SI value} of the file's start state (ROS: a
        DisplayTrajectory's trajectory_start), or None.

    Returns:
      (per robot joint: its index in `names` (int) or its pinned value (float), the
      names that are not robot joints, {pinned joint: where its value came from}).
    """
    fixed = dict(fixed or {})
    everything_home = fixed.pop(HOME, None) == HOME
    home = robot_home(robot, np.float64)
    for name, value in fixed.items():
        if value == HOME and name in robot.joint_names:
            fixed[name] = float(home[robot.joint_names.index(name)])
    robot_joints, file_names = set(robot.joint_names), set(names)
    for name, value in fixed.items():
        if name not in robot_joints:
            shown = ", ".join(robot.joint_names[:6]) + (", ..." if robot.n_joints > 6 else "")
            raise ValueError(
                f"{path}: --fixed {name}: not a joint of robot {robot.name!r} (its joints: {shown})"
            )
        if name in file_names:
            raise ValueError(
                f"{path}: --fixed {name}: {field} gives this joint; drop --fixed {name} or "
                f"the joint"
            )
        if not _is_finite_number(value):
            raise ValueError(f"{path}: --fixed {name}: {short_repr(value)} is not a finite number")
    pinned = {n: "--fixed" for n in fixed}
    for j, name in enumerate(robot.joint_names):
        if name in file_names or name in fixed:
            continue
        if start and name in start:
            fixed[name], pinned[name] = float(start[name]), "trajectory_start"
        elif everything_home:
            fixed[name], pinned[name] = float(home[j]), HOME
    missing = [n for n in robot.joint_names if n not in file_names and n not in fixed]
    if missing:
        more = f" and {len(missing) - 4} more" if len(missing) > 4 else ""
        raise ValueError(
            f"{path}: {field} lacks robot joint(s) {missing[:4]}{more}: give them, or pin "
            f"each with --fixed NAME=VALUE (SI units), or all at home with --fixed home"
        )
    index = {n: i for i, n in enumerate(names)}
    columns = [index[n] if n in index else float(fixed[n]) for n in robot.joint_names]
    return columns, tuple(n for n in names if n not in robot_joints), pinned


def _is_finite_number(value) -> bool:
    """A real, finite number (not a bool, not text)."""
    if isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except (TypeError, ValueError, OverflowError):
        return False


def _assemble(robot: Robot, values: np.ndarray, columns: list) -> np.ndarray:
    """(T, n_joints) float64: column `c` of (T, k) `values` where columns[j] is an int,
    else the fixed value columns[j]."""
    q = np.empty((len(values), robot.n_joints))
    for j, c in enumerate(columns):
        q[:, j] = values[:, c] if isinstance(c, int) else c
    return q


def save_trajectory(robot: Robot, path, q, times=None) -> None:
    """Write a path as a ROS 2 `trajectory_msgs/JointTrajectory` file that `dlgjk
    check`, `dlgjk view` and `read_path_file` read back (and ROS tools load).

    Args:
      robot: the robot (`joint_names`).
      path: the file: `.yaml` / `.yml` or `.json` (written atomically).
      q: (T, n_joints) joint values in `robot.joint_names` order, SI units.
      times: (T,) non-decreasing seconds from the start (`time_from_start`), or None
        to write no time stamps.

    Raises:
      ValueError: a CSV or other suffix, a shape other than (T, n_joints) with T >= 1,
        non-finite values, or bad times.
    """
    import json

    import yaml

    kind = path_format(path)
    if kind == "csv":
        raise ValueError(f"{path}: save_trajectory writes .yaml, .yml or .json, not CSV")
    q = np.asarray(q, np.float64)
    if q.ndim != 2 or q.shape[1] != robot.n_joints or len(q) == 0:
        raise ValueError(f"{path}: q must have shape (T, {robot.n_joints}), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"{path}: q holds values that are not finite numbers")
    points = [{"positions": row.tolist()} for row in q]
    if times is not None:
        t = np.asarray(times, np.float64)
        if t.shape != (len(q),) or not np.isfinite(t).all() or (t < 0).any():
            raise ValueError(f"{path}: times must be ({len(q)},) finite seconds >= 0")
        if (np.diff(t) < 0).any():
            raise ValueError(f"{path}: times must not decrease")
        for point, seconds in zip(points, t.tolist(), strict=True):
            sec = math.floor(seconds)
            nanosec = min(round((seconds - sec) * 1e9), 999_999_999)
            point["time_from_start"] = {"sec": sec, "nanosec": nanosec}
    message = {"joint_names": list(robot.joint_names), "points": points}
    if kind == "json":
        atomic_write(path, json.dumps(message))
    else:
        atomic_write(path, yaml.safe_dump(message, sort_keys=False, default_flow_style=None))
