"""Robot descriptions: the TOML file format, its validation, and the `Robot` type.

A robot is a set of serial arms described by D-H rows (paper Eq. 1), each with
convex colliders attached to any of its frames, and a list of arm pairs to check
(the paper's dual-manipulator systems). The file format is documented in
README.md ("Robot description files"); `four_arm` ships in `dlgjk_jax/robots/`.

Units: the file states its own (`[units] length = "mm" | "m"`, `angle = "deg" |
"rad"`); everything a `Robot` holds is SI (metres, radians; ROS REP 103).

`Robot` is static data: it is hashable (by the fingerprint of its description)
so jitted functions take it as a static argument and fold its geometry into the
compiled program.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pathlib
import tomllib
from typing import Any

import numpy as np

ROBOTS_DIR = pathlib.Path(__file__).parent / "robots"
LENGTH_TO_M = {"mm": 1e-3, "m": 1.0}
ANGLE_TO_RAD = {"deg": math.pi / 180.0, "rad": 1.0}
JOINT_TYPES = ("revolute", "prismatic")
COPLANAR_RTOL = 1e-6  # smallest/largest principal extent below this: a flat point set


class RobotFileError(ValueError):
    """A robot description file is malformed; the message names the file and field."""


@dataclasses.dataclass(frozen=True, eq=False)
class Collider:
    """One convex collider: the convex hull of `points`, rigidly attached to a frame."""

    arm: str
    """Name of the arm that carries it."""
    frame: int
    """D-H frame index it is attached to (0 = arm base, 2 = the paper's T2)."""
    name: str
    """Name from the description file, e.g. `"upper_arm"`."""
    points: np.ndarray
    """(n, 3) hull vertices in that frame, metres (interior points are dropped)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A multi-manipulator robot made of D-H arms; all arrays in SI units.

    Equality and hashing use `fingerprint`, the SHA-256 of the description's
    canonical content, so two loads of the same file are interchangeable as jit
    static arguments.
    """

    name: str
    source: str
    """Path of the description file it was read from."""
    fingerprint: str
    """SHA-256 hex digest of the canonical JSON form of the parsed description."""
    arm_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    """`n_arms * n_arm_joints` names `"ARM.joint"` in arm order."""
    joint_types: tuple[str, ...]
    """`"revolute"` or `"prismatic"` per joint, same order as `joint_names`."""
    lower: np.ndarray
    """(n_joints,) lower joint limits, metres or radians."""
    upper: np.ndarray
    """(n_joints,) upper joint limits, metres or radians."""
    step: np.ndarray
    """(n_joints,) motor step of each joint (paper Table 1), metres or radians."""
    dh: np.ndarray
    """(n_arms, n_arm_joints, 4) D-H rows [theta offset rad, d offset m, a m, alpha rad]."""
    base: np.ndarray
    """(n_arms, 4, 4) fixed transform from the robot base T0 to each arm's frame 0."""
    pairs: tuple[tuple[str, str], ...]
    """Arm pairs to check, e.g. `(("LF", "RF"), ...)`."""
    colliders: tuple[Collider, ...]

    def __hash__(self) -> int:
        return hash(self.fingerprint)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Robot) and other.fingerprint == self.fingerprint

    def __repr__(self) -> str:
        return (
            f"Robot({self.name!r}, arms={self.arm_names}, joints={len(self.joint_names)}, "
            f"colliders={len(self.colliders)}, pairs={self.pairs})"
        )

    @property
    def n_arms(self) -> int:
        return len(self.arm_names)

    @property
    def n_arm_joints(self) -> int:
        return self.dh.shape[1]

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def is_prismatic(self) -> np.ndarray:
        """(n_arms, n_arm_joints) True where the joint is prismatic (moves d_i)."""
        kinds = np.array([t == "prismatic" for t in self.joint_types])
        return kinds.reshape(self.n_arms, self.n_arm_joints)

    def arm_index(self, arm: str) -> int:
        try:
            return self.arm_names.index(arm)
        except ValueError:
            raise KeyError(
                f"robot {self.name!r} has no arm {arm!r}; arms: {self.arm_names}"
            ) from None

    def joint_index(self, arm: str, joint: str) -> int:
        """Index into the 16-vector of `"ARM.joint"`, e.g. `("LF", "lift")`."""
        name = f"{arm}.{joint}"
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"robot {self.name!r} has no joint {name!r}") from None

    def pair_index(self, pair: str | tuple[str, str]) -> int:
        """Index of an arm pair given as `("LF", "RF")` or `"LF-RF"`."""
        key = tuple(pair.split("-")) if isinstance(pair, str) else tuple(pair)
        for i, p in enumerate(self.pairs):
            if p == key:
                return i
        names = ", ".join("-".join(p) for p in self.pairs)
        raise KeyError(f"robot {self.name!r} has no arm pair {pair!r}; pairs: {names}")


def load_robot(name_or_path: str | pathlib.Path) -> Robot:
    """Read and validate a robot description.

    Args:
      name_or_path: a shipped robot's name (`"four_arm"`) or a path to a `.toml` file.

    Returns:
      The `Robot`, in SI units.

    Raises:
      RobotFileError: the file is missing or malformed; the message names the file
        and the offending field.
    """
    path = pathlib.Path(name_or_path)
    if not path.suffix and not path.exists():
        path = ROBOTS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        shipped = sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))
        raise RobotFileError(f"{name_or_path}: no such robot file (shipped robots: {shipped})")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise RobotFileError(f"{path}: not valid TOML: {err}") from err
    return robot_from_dict(data, source=str(path))


def fingerprint_of(data: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON form of a parsed description (comments and
    formatting of the file do not change it)."""
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(canonical.encode()).hexdigest()


class _Reader:
    """Field access that names the file and the field path in every error."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, msg: str) -> None:
        raise RobotFileError(f"{self.source}: {where}: {msg}")

    def get(self, table: dict, key: str, where: str, kind: type | tuple, default=...):
        if key not in table:
            if default is not ...:
                return default
            self.fail(f"{where}.{key}" if where else key, "missing required field")
        value = table[key]
        if kind in (float, (float,)) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind):
            self.fail(f"{where}.{key}" if where else key, f"expected {kind}, got {value!r}")
        return value

    def number(self, table: dict, key: str, where: str, default=...) -> float:
        value = self.get(table, key, where, float, default)
        if not math.isfinite(value):
            self.fail(f"{where}.{key}", f"not a finite number: {value!r}")
        return value


def robot_from_dict(data: dict[str, Any], *, source: str = "<dict>") -> Robot:
    """Build a `Robot` from a parsed description (see `load_robot`)."""
    rd = _Reader(source)
    name = rd.get(data, "name", "", str)
    units = rd.get(data, "units", "", dict, {"length": "m", "angle": "rad"})
    length_unit = rd.get(units, "length", "units", str)
    angle_unit = rd.get(units, "angle", "units", str)
    if length_unit not in LENGTH_TO_M:
        rd.fail("units.length", f"unknown unit {length_unit!r}; use one of {list(LENGTH_TO_M)}")
    if angle_unit not in ANGLE_TO_RAD:
        rd.fail("units.angle", f"unknown unit {angle_unit!r}; use one of {list(ANGLE_TO_RAD)}")
    to_m, to_rad = LENGTH_TO_M[length_unit], ANGLE_TO_RAD[angle_unit]

    arms = rd.get(data, "arms", "", list)
    if not arms:
        rd.fail("arms", "at least one arm is required")
    arm_names, joint_names, joint_types = [], [], []
    lower, upper, step, dh, base, colliders = [], [], [], [], [], []
    n_arm_joints = None
    for i, arm in enumerate(arms):
        where = f"arms[{i}]"
        arm_name = rd.get(arm, "name", where, str)
        if arm_name in arm_names:
            rd.fail(f"{where}.name", f"duplicate arm name {arm_name!r}")
        arm_names.append(arm_name)
        joints = rd.get(arm, "joints", where, list)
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
            jw = f"{where}.joints[{j}]"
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
            joint_names.append(f"{arm_name}.{jname}")
            joint_types.append(jtype)
            lower.append(lo * scale)
            upper.append(hi * scale)
            step.append(st * scale)
            rows.append(
                [
                    rd.number(joint, "theta", jw, 0.0) * to_rad,
                    rd.number(joint, "d", jw, 0.0) * to_m,
                    rd.number(joint, "a", jw, 0.0) * to_m,
                    rd.number(joint, "alpha", jw, 0.0) * to_rad,
                ]
            )
        dh.append(rows)
        base.append(_read_base(rd, arm, where, to_m, to_rad))
        for k, col in enumerate(rd.get(arm, "colliders", where, list, [])):
            cw = f"{where}.colliders[{k}]"
            frame = rd.get(col, "frame", cw, int)
            if not 0 <= frame <= n_arm_joints:
                rd.fail(f"{cw}.frame", f"frame {frame} outside 0..{n_arm_joints}")
            points = _read_points(rd, col, cw) * to_m
            colliders.append(
                Collider(arm_name, frame, rd.get(col, "name", cw, str, f"c{k}"), points)
            )

    pairs = []
    for p, pair in enumerate(rd.get(data, "pairs", "", list)):
        if not (
            isinstance(pair, list) and len(pair) == 2 and all(isinstance(s, str) for s in pair)
        ):
            rd.fail(f"pairs[{p}]", f"expected two arm names, got {pair!r}")
        for s in pair:
            if s not in arm_names:
                rd.fail(f"pairs[{p}]", f"unknown arm name {s!r}; arms are {arm_names}")
        if pair[0] == pair[1]:
            rd.fail(f"pairs[{p}]", f"an arm pair needs two different arms, got {pair!r}")
        for s in pair:
            if not any(c.arm == s for c in colliders):
                rd.fail(f"pairs[{p}]", f"arm {s!r} has no colliders")
        pairs.append((pair[0], pair[1]))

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
        dh=np.array(dh),
        base=np.array(base),
        pairs=tuple(pairs),
        colliders=tuple(colliders),
    )


def _read_base(rd: _Reader, arm: dict, where: str, to_m: float, to_rad: float) -> np.ndarray:
    """Optional `base = {xyz = [..], rpy = [..]}` (fixed X-Y-Z roll-pitch-yaw, URDF's)."""
    table = rd.get(arm, "base", where, dict, {})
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


def _read_points(rd: _Reader, col: dict, where: str) -> np.ndarray:
    """Collider points as an (n, 3) array of hull vertices; rejects flat or short sets."""
    raw = rd.get(col, "points", where, list)
    for r, row in enumerate(raw):
        if not (isinstance(row, list) and len(row) == 3):
            rd.fail(f"{where}.points[{r}]", f"expected [x, y, z], got {row!r}")
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                rd.fail(f"{where}.points[{r}]", f"not a finite number: {v!r}")
    points = np.array(raw, dtype=float).reshape(-1, 3)
    if len(points) < 4:
        rd.fail(
            f"{where}.points", f"a 3-D convex collider needs at least 4 points, got {len(points)}"
        )
    centered = points - points.mean(axis=0)
    singular = np.linalg.svd(centered, compute_uv=False)
    if singular[-1] <= COPLANAR_RTOL * singular[0]:
        rd.fail(
            f"{where}.points", "all points are coplanar (or collinear): the collider has no volume"
        )
    from scipy.spatial import ConvexHull  # Qhull

    return points[np.sort(ConvexHull(points).vertices)]
