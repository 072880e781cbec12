"""Robot description files in TOML: serial D-H arms (paper Eq. 1 and Table 2).

The format is documented in docs/robot-format.md; `four_arm` ships beside this
module. A D-H row becomes a link with the joint motion about z first and the row's
fixed part Rz(theta0) Tz(d0) Tx(a) Rx(alpha) after it (Rz and Tz commute with the
motion), so D-H and URDF robots go through the same forward kinematics
(`kinematics.link_frames`).

Units: the file states its own (`[units] length = "mm" | "m"`, `angle = "deg" |
"rad"`); the `Robot` built is SI.
"""

from __future__ import annotations

import math
from typing import Any, NoReturn

import numpy as np

from ..files import unknown_key_hint
from ..geometry import hull
from .types import Collider, Link, Robot, RobotFileError, fingerprint_of, pair_problem

LENGTH_TO_M = {"mm": 1e-3, "m": 1.0}
ANGLE_TO_RAD = {"deg": math.pi / 180.0, "rad": 1.0}
JOINT_TYPES = ("revolute", "prismatic")
KEYS = {
    "": ("name", "description", "pairs", "units", "arms"),
    "units": ("length", "angle"),
    "arm": ("name", "source", "description", "base", "joints", "colliders"),
    "base": ("xyz", "rpy"),
    "joint": ("name", "type", "lower", "upper", "step", "theta", "d", "a", "alpha"),
    "collider": ("name", "frame", "points"),
}
"""The keys each table of a robot file may hold; any other key is refused (a
misspelled optional key, `bsae` for `base`, would otherwise be ignored silently)."""


class _Reader:
    """Field access that names the file and the field path in every error."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, msg: str) -> NoReturn:
        raise RobotFileError(f"{self.source}: {where}: {msg}")

    def known(self, table: dict, kind: str, where: str) -> None:
        """Refuse a key of `table` that `KEYS[kind]` does not list, naming the nearest
        valid key."""
        for key in table:
            if key not in KEYS[kind]:
                self.fail(
                    f"{where}.{key}" if where else str(key),
                    f"unknown key (valid here: {', '.join(KEYS[kind])})"
                    + unknown_key_hint(key, KEYS[kind]),
                )

    def get(self, table: dict, key: str, where: str, kind: type | tuple, default=...):
        if key not in table:
            if default is not ...:
                return default
            self.fail(f"{where}.{key}" if where else key, "missing required field")
        value = table[key]
        if kind in (float, (float,)) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
            self.fail(f"{where}.{key}" if where else key, f"expected {kind}, got {value!r}")
        if not isinstance(value, kind):
            self.fail(f"{where}.{key}" if where else key, f"expected {kind}, got {value!r}")
        return value

    def tables(self, table: dict, key: str, where: str, default=...) -> list[dict]:
        """A list of tables (`[[key]]`), each entry checked to be a table."""
        items = self.get(table, key, where, list, default)
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                self.fail(
                    f"{where}.{key}[{i}]" if where else f"{key}[{i}]",
                    f"expected a table ([[{key}]]), got {item!r}",
                )
        return items

    def number(self, table: dict, key: str, where: str, default=...) -> float:
        value = self.get(table, key, where, float, default)
        if not math.isfinite(value):
            self.fail(f"{where}.{key}", f"not a finite number: {value!r}")
        return value


def robot_from_dict(data: dict[str, Any], *, source: str = "<dict>") -> Robot:
    """Build a `Robot` from a parsed description (see `load_robot`)."""
    rd = _Reader(source)
    rd.known(data, "", "")
    name = rd.get(data, "name", "", str)
    to_m, to_rad = _read_units(rd, data)

    arms = rd.tables(data, "arms", "")
    if not arms:
        rd.fail("arms", "at least one arm is required")
    arm_names, joint_names, joint_types = [], [], []
    lower, upper, step, dh, base, colliders, links = [], [], [], [], [], [], []
    n_arm_joints = None
    for i, arm in enumerate(arms):
        where = f"arms[{i}]"
        rd.known(arm, "arm", where)
        arm_name = rd.get(arm, "name", where, str)
        if arm_name in arm_names:
            rd.fail(f"{where}.name", f"duplicate arm name {arm_name!r}")
        arm_names.append(arm_name)
        joints = rd.tables(arm, "joints", where)
        if n_arm_joints is None:
            n_arm_joints = len(joints)
        if not joints or len(joints) != n_arm_joints:
            rd.fail(
                f"{where}.joints",
                f"every arm needs the same number (>0) of joints, "
                f"got {len(joints)} here and {n_arm_joints} in arms[0]",
            )
        rows = []
        for j, joint in enumerate(joints):
            jname, jtype, limits, row = _read_joint(rd, joint, f"{where}.joints[{j}]", to_m, to_rad)
            _check_new_joint(rd, f"{where}.joints[{j}]", arm_name, jname, joint_names)
            joint_names.append(f"{arm_name}.{jname}")
            joint_types.append(jtype)
            for values, v in zip((lower, upper, step), limits, strict=True):
                values.append(v)
            rows.append(row)
        dh.append(rows)
        base.append(_read_base(rd, arm, where, to_m, to_rad))
        first = len(links)
        types = joint_types[-len(rows) :]
        links += _dh_links(arm_name, base[-1], rows, types, first, len(lower) - len(rows))
        colliders += _read_colliders(rd, arm, where, arm_name, n_arm_joints, first, to_m)

    pairs = _read_pairs(rd, data, arm_names, colliders)
    return Robot(
        name=name,
        source=source,
        fingerprint=fingerprint_of(data),
        arm_names=tuple(arm_names),
        joint_names=tuple(joint_names),
        joint_types=tuple(joint_types),
        lower=np.array(lower),
        upper=np.array(upper),
        step=np.array(step),
        links=tuple(links),
        pairs=tuple(pairs),
        colliders=tuple(colliders),
        dh=np.array(dh),
        base=np.array(base),
    )


def _check_new_joint(rd: _Reader, jw: str, arm_name: str, jname: str, joint_names) -> None:
    """Refuse a joint name the arm already has."""
    if f"{arm_name}.{jname}" in joint_names:
        rd.fail(
            f"{jw}.name",
            f"duplicate joint name {jname!r}: joint {arm_name}.{jname} is defined twice",
        )


def _read_pairs(rd: _Reader, data: dict, arm_names, colliders) -> list[tuple[str, str]]:
    """The `pairs` list: at least one, each by the one pair rule (`types.pair_problem`)."""
    listed = rd.get(data, "pairs", "", list)
    if not listed:
        rd.fail("pairs", 'name at least one arm pair to check, e.g. pairs = [["LF", "RF"]]')
    pairs = []
    for p, pair in enumerate(listed):
        problem = pair_problem(pair, arm_names, colliders)
        if problem:
            rd.fail(f"pairs[{p}]", problem)
        pairs.append((pair[0], pair[1]))
    return pairs


def _read_units(rd: _Reader, data: dict) -> tuple[float, float]:
    """(metres per file length unit, radians per file angle unit)."""
    units = rd.get(data, "units", "", dict, {"length": "m", "angle": "rad"})
    rd.known(units, "units", "units")
    length_unit = rd.get(units, "length", "units", str)
    angle_unit = rd.get(units, "angle", "units", str)
    if length_unit not in LENGTH_TO_M:
        rd.fail("units.length", f"unknown unit {length_unit!r}; use one of {list(LENGTH_TO_M)}")
    if angle_unit not in ANGLE_TO_RAD:
        rd.fail("units.angle", f"unknown unit {angle_unit!r}; use one of {list(ANGLE_TO_RAD)}")
    return LENGTH_TO_M[length_unit], ANGLE_TO_RAD[angle_unit]


def _read_joint(rd: _Reader, joint: dict, jw: str, to_m: float, to_rad: float):
    """(name, type, (lower, upper, step) in SI, D-H row [theta rad, d m, a m, alpha rad])
    of one `[[arms.joints]]` table."""
    rd.known(joint, "joint", jw)
    jname = rd.get(joint, "name", jw, str)
    jtype = rd.get(joint, "type", jw, str)
    if jtype not in JOINT_TYPES:
        rd.fail(f"{jw}.type", f"unknown joint type {jtype!r}; use one of {JOINT_TYPES}")
    scale = to_m if jtype == "prismatic" else to_rad
    lo, hi = rd.number(joint, "lower", jw), rd.number(joint, "upper", jw)
    if not lo <= hi:
        rd.fail(f"{jw}.lower", f"lower limit {lo} exceeds upper limit {hi}")
    st = rd.number(joint, "step", jw, 0.0)
    if st < 0:
        rd.fail(f"{jw}.step", f"motor step must be >= 0, got {st}")
    row = [
        rd.number(joint, "theta", jw, 0.0) * to_rad,
        rd.number(joint, "d", jw, 0.0) * to_m,
        rd.number(joint, "a", jw, 0.0) * to_m,
        rd.number(joint, "alpha", jw, 0.0) * to_rad,
    ]
    return jname, jtype, (lo * scale, hi * scale, st * scale), row


def _read_colliders(rd, arm: dict, where: str, arm_name: str, n_frames: int, first: int, to_m):
    """The arm's `[[arms.colliders]]`, on links `first + frame` of `Robot.links`."""
    out = []
    for k, col in enumerate(rd.tables(arm, "colliders", where, [])):
        cw = f"{where}.colliders[{k}]"
        rd.known(col, "collider", cw)
        frame = rd.get(col, "frame", cw, int)
        if not 0 <= frame <= n_frames:
            rd.fail(f"{cw}.frame", f"frame {frame} outside 0..{n_frames}")
        points, added = _read_points(rd, col, cw, to_m)
        name_k = rd.get(col, "name", cw, str, f"c{k}")
        out.append(Collider(arm_name, frame, name_k, points, first + frame, added))
    return out


def dh_fixed_part(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """(4, 4) Rz(theta) Tz(d) Tx(a) Rx(alpha): paper Eq. (1) at zero joint motion."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1],
        ]
    )


def _dh_links(arm: str, base: np.ndarray, rows, types, first: int, start: int) -> list[Link]:
    """Links `ARM.T0..Tn` of one D-H arm: T0 at index `first` of `Robot.links`, joint i
    of the arm at q index `start + i`.

    Joint i turns about (or slides along) z of frame i-1, then the row's fixed part
    follows: T_i = T_{i-1} @ motion(z, q_i) @ Rz(theta0) Tz(d0) Tx(a) Rx(alpha), which
    is Eq. (1) with theta = theta0 + q_i (revolute) or d = d0 + q_i (prismatic),
    because Rz and Tz commute with rotations about and translations along z.
    """
    z = np.array([0.0, 0.0, 1.0])
    links = [Link(f"{arm}.T0", -1, np.asarray(base, float), z, -1)]
    for i, row in enumerate(rows):
        links.append(
            Link(
                f"{arm}.T{i + 1}",
                first + i,
                np.eye(4),
                z,
                start + i,
                prismatic=types[i] == "prismatic",
                post=dh_fixed_part(*row),
            )
        )
    return links


def _read_base(rd: _Reader, arm: dict, where: str, to_m: float, to_rad: float) -> np.ndarray:
    """Optional `base = {xyz = [..], rpy = [..]}` (fixed X-Y-Z roll-pitch-yaw, URDF's)."""
    table = rd.get(arm, "base", where, dict, {})
    rd.known(table, "base", f"{where}.base")
    xyz = [rd.number({"v": v}, "v", f"{where}.base.xyz") for v in table.get("xyz", [0, 0, 0])]
    rpy = [rd.number({"v": v}, "v", f"{where}.base.rpy") for v in table.get("rpy", [0, 0, 0])]
    if len(xyz) != 3 or len(rpy) != 3:
        rd.fail(f"{where}.base", "xyz and rpy need three numbers each")
    roll, pitch, yaw = (v * to_rad for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    transform = np.eye(4)
    transform[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    transform[:3, 3] = np.array(xyz) * to_m
    return transform


def _read_points(rd: _Reader, col: dict, where: str, to_m: float) -> tuple[np.ndarray, float]:
    """Collider points in metres as an (n, 3) array of convex polytope vertices, n <=
    `hull.MAX_VERTICES`: the hull vertices themselves, or a containing polytope
    (`hull.containing_hull`, never smaller) for larger point sets, with the metres it
    adds; rejects flat or short sets."""
    raw = rd.get(col, "points", where, list)
    for r, row in enumerate(raw):
        if not (isinstance(row, list) and len(row) == 3):
            rd.fail(f"{where}.points[{r}]", f"expected [x, y, z], got {row!r}")
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                rd.fail(f"{where}.points[{r}]", f"not a finite number: {v!r}")
    points = np.array(raw, dtype=float).reshape(-1, 3) * to_m
    try:
        return hull.containing_hull(points)
    except ValueError as err:
        rd.fail(f"{where}.points", str(err))
