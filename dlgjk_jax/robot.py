"""Robot descriptions: the TOML file format, its validation, and the `Robot` type.

A `Robot` is a tree of links (`Link`: a fixed origin, a joint motion about or along an
axis, an optional fixed transform after it), convex colliders attached to links and
grouped into named arms, and the arm pairs to check (the paper's dual-manipulator
systems). Two sources build it: TOML files of serial D-H arms (paper Eq. 1; the format
is documented in README.md, "Robot description files"; `four_arm` ships in
`dlgjk_jax/robots/`) and URDF files (`dlgjk_jax.urdf.robot_from_urdf`). A D-H row
becomes a link with the joint motion about z first and the row's fixed part
Rz(theta0) Tz(d0) Tx(a) Rx(alpha) after it (Rz and Tz commute with the motion), so
both go through the same forward kinematics (`kinematics.link_frames`).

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
class Link:
    """One link of the kinematic tree: its frame is
    `T_parent @ origin @ motion(axis, scale * q[joint] + offset) @ post`."""

    name: str
    """`"ARM.Tf"` (frame f of a D-H arm) or the URDF link name."""
    parent: int
    """Index of the parent link in `Robot.links` (< own index), -1 for the base T0."""
    origin: np.ndarray
    """(4, 4) parent frame to joint frame at q = 0, metres."""
    axis: np.ndarray
    """(3,) unit joint axis in the joint frame."""
    joint: int
    """Index into q of the joint that moves it, -1 for a fixed link."""
    prismatic: bool = False
    """True: translation along `axis` (metres); False: rotation about it (radians)."""
    scale: float = 1.0
    """Joint value multiplier (URDF mimic joints; 1 otherwise)."""
    offset: float = 0.0
    """Joint value offset (URDF mimic joints; 0 otherwise), metres or radians."""
    post: np.ndarray | None = None
    """(4, 4) fixed transform after the motion (the D-H row's fixed part), or None."""


@dataclasses.dataclass(frozen=True, eq=False)
class Collider:
    """One convex collider: the convex hull of `points`, rigidly attached to a link."""

    arm: str
    """Name of the arm (link group) that carries it."""
    frame: int
    """Position in its arm: the D-H frame index (0 = arm base, 2 = the paper's T2),
    for URDF robots the index of its link among the arm's links."""
    name: str
    """Name from the description file, e.g. `"upper_arm"`."""
    points: np.ndarray
    """(n, 3) hull vertices in the link frame, metres (interior points are dropped)."""
    link: int = -1
    """Index of its link in `Robot.links`."""


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A multi-manipulator robot: a link tree with colliders grouped into arms; SI units.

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
    """Joint names: `"ARM.joint"` in arm order (D-H files) or URDF joint names."""
    joint_types: tuple[str, ...]
    """`"revolute"`, `"prismatic"` or `"continuous"` per joint, `joint_names` order."""
    lower: np.ndarray
    """(n_joints,) lower joint limits, metres or radians (-inf: continuous)."""
    upper: np.ndarray
    """(n_joints,) upper joint limits, metres or radians (+inf: continuous)."""
    step: np.ndarray
    """(n_joints,) motor step of each joint (paper Table 1), metres or radians (0: none)."""
    links: tuple[Link, ...]
    """The kinematic tree, parents before children."""
    pairs: tuple[tuple[str, str], ...]
    """Arm pairs to check, e.g. `(("LF", "RF"), ...)`; `("A", "A")` checks arm A
    against itself (links neither equal nor joined by one joint)."""
    colliders: tuple[Collider, ...]
    dh: np.ndarray | None = None
    """(n_arms, n_arm_joints, 4) D-H rows [theta offset rad, d offset m, a m, alpha rad]
    (robots from D-H files; None for URDF robots)."""
    base: np.ndarray | None = None
    """(n_arms, 4, 4) fixed transform from T0 to each D-H arm's frame 0 (or None)."""
    disabled: frozenset = frozenset()
    """Link-name pairs `frozenset({a, b})` never checked (an SRDF's disable_collisions)."""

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
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def is_prismatic(self) -> np.ndarray:
        """(n_joints,) True where the joint is prismatic (metres)."""
        return np.array([t == "prismatic" for t in self.joint_types])

    @property
    def sample_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (n_joints,): the limits, with [-pi, pi] for continuous
        joints (a full turn): where random or mid-range configurations are drawn."""
        lower = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        upper = np.where(np.isfinite(self.upper), self.upper, np.pi)
        return lower, upper

    def link_index(self, name: str) -> int:
        """Index into `links` (and into `forward_kinematics`' link axis), e.g. `"RF.T2"`."""
        for i, link in enumerate(self.links):
            if link.name == name:
                return i
        raise KeyError(f"robot {self.name!r} has no link {name!r}")

    def arm_joints(self) -> np.ndarray:
        """(n_arms, n_joints) bool: joint j moves some collider of arm i."""
        out = np.zeros((self.n_arms, self.n_joints), bool)
        for c in self.colliders:
            link = c.link
            while link >= 0:
                if self.links[link].joint >= 0:
                    out[self.arm_index(c.arm), self.links[link].joint] = True
                link = self.links[link].parent
        return out

    def collider_pairs(self, arm_a: str, arm_b: str) -> list[tuple[int, int]]:
        """Collider index pairs checked for the arm pair (arm_a, arm_b).

        Different arms: every collider of one against every collider of the other.
        One arm against itself: pairs on different links not joined by one joint.
        Both minus the link pairs in `disabled`.
        """
        out = []
        for i, ci in enumerate(self.colliders):
            if ci.arm != arm_a:
                continue
            for j, cj in enumerate(self.colliders):
                if cj.arm != arm_b or (arm_a == arm_b and j <= i):
                    continue
                la, lb = self.links[ci.link], self.links[cj.link]
                if arm_a == arm_b and (
                    ci.link == cj.link or la.parent == cj.link or lb.parent == ci.link
                ):
                    continue
                if frozenset((la.name, lb.name)) in self.disabled:
                    continue
                out.append((i, j))
        return out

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


def load_robot(name_or_path: str | pathlib.Path, **urdf_options) -> Robot:
    """Read and validate a robot description.

    Args:
      name_or_path: a shipped robot's name (`"four_arm"`), a path to a `.toml` file,
        or a path to a `.urdf` file.
      **urdf_options: for a URDF: `arms` (required), `pairs`, `srdf`, `package_dirs`,
        `self_collision`, `max_vertices`; see `dlgjk_jax.urdf.robot_from_urdf`.

    Returns:
      The `Robot`, in SI units.

    Raises:
      RobotFileError: the file is missing or malformed; the message names the file
        and the offending field.
    """
    path = pathlib.Path(name_or_path)
    if path.suffix.lower() == ".urdf":
        from .urdf import robot_from_urdf

        return robot_from_urdf(path, **urdf_options)
    if urdf_options:
        raise TypeError(f"options {sorted(urdf_options)} apply to URDF files only")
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
    lower, upper, step, dh, base, colliders, links = [], [], [], [], [], [], []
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
            if f"{arm_name}.{jname}" in joint_names:
                rd.fail(
                    f"{jw}.name",
                    f"duplicate joint name {jname!r}: joint {arm_name}.{jname} is defined twice",
                )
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
        first = len(links)
        types = joint_types[-len(rows) :]
        links += _dh_links(arm_name, base[-1], rows, types, first, len(lower) - len(rows))
        for k, col in enumerate(rd.get(arm, "colliders", where, list, [])):
            cw = f"{where}.colliders[{k}]"
            frame = rd.get(col, "frame", cw, int)
            if not 0 <= frame <= n_arm_joints:
                rd.fail(f"{cw}.frame", f"frame {frame} outside 0..{n_arm_joints}")
            points = _read_points(rd, col, cw) * to_m
            name_k = rd.get(col, "name", cw, str, f"c{k}")
            colliders.append(Collider(arm_name, frame, name_k, points, first + frame))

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
        links=tuple(links),
        pairs=tuple(pairs),
        colliders=tuple(colliders),
        dh=np.array(dh),
        base=np.array(base),
    )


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
