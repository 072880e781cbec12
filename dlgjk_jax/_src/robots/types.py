"""The robot model: a `Robot` is a tree of links with convex colliders grouped into arms.

A `Robot` is a tree of links (`Link`: a fixed origin, a joint motion about or along an
axis, an optional fixed transform after it), convex colliders attached to links and
grouped into named arms, and the arm pairs to check (the paper's dual-manipulator
systems). The readers beside this module build it: `toml_reader` (serial D-H arms,
paper Eq. 1) and `urdf_reader` (URDF/SRDF); `io.load_robot` dispatches between them.
Everything a `Robot` holds is SI (metres, radians; ROS REP 103).

`Robot` is static data: it is hashable (by the fingerprint of its description)
so jitted functions take it as a static argument and fold its geometry into the
compiled program.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from typing import Any

import numpy as np

BODY_GROUP = "body"
"""The link group of a URDF robot's collision links outside every named arm (torso,
head, base, legs): checked against each arm, and within itself where joints move its
links apart. It is not a name a user's arm can take."""
SCENE_GROUPS = ("world", "attached")
"""The groups of a scene: its obstacles and its attached objects (`scene.WORLD_GROUP`,
`scene.ATTACHED_GROUP`)."""
OTHER_GROUPS = (BODY_GROUP,) + SCENE_GROUPS
"""The groups that are not arms: the body and a scene's."""


def is_scene_pair(pair) -> bool:
    """Whether a group pair involves a scene's group (`SCENE_GROUPS`): no learned model
    gates it, so GJK checks it in every state."""
    return bool(set(pair) & set(SCENE_GROUPS))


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
    own_body: bool = False
    """True: an attached object (`scene.Attached`), fixed to its parent link but checked
    against every other link (`Robot.links_move_apart`)."""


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
    added_m: float = 0.0
    """How much the collider adds to the shape it stands for, metres: the largest
    distance of a point of it from that shape (0 where it is the shape's exact hull;
    see `hull.containing_hull`). A verdict of "collision" may come from a pair whose
    true clearance is up to the two colliders' `added_m` together."""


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
    against itself; an arm is also `BODY_GROUP` (see `collider_pairs` for which
    collider pairs each checks)."""
    colliders: tuple[Collider, ...]
    dh: np.ndarray | None = None
    """(n_arms, n_arm_joints, 4) D-H rows [theta offset rad, d offset m, a m, alpha rad]
    (robots from D-H files; None for URDF robots)."""
    base: np.ndarray | None = None
    """(n_arms, 4, 4) fixed transform from T0 to each D-H arm's frame 0 (or None)."""
    disabled: frozenset = frozenset()
    """Link-name pairs `frozenset({a, b})` never checked (an SRDF's disable_collisions)."""
    filter_colliders: frozenset = frozenset()
    """`(arm, name)` of the colliders whose pairs `filter_pairs` decides (an MJCF
    robot's: the geoms MuJoCo collides); a pair with any other collider (a scene's,
    whose groups no robot arm may take) follows the link rule."""
    filter_pairs: frozenset = frozenset()
    """Pairs `frozenset({(arm, name), (arm, name)})` of `filter_colliders` that are
    checked (an MJCF robot: the geom pairs MuJoCo's collision filter tests,
    `mjcf_pairs`)."""
    scene_base: str = ""
    """The fingerprint of this robot without its scene ("" for a robot without one):
    a scene adds colliders and pairs but moves no arm collider, so models trained for
    that robot's arm pairs serve this one (`model_file.trained_for`)."""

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
    def has_motor_grid(self) -> bool:
        """True for robots from D-H files (`dh` given): their joints move on motor
        grids, so DLNet trains on the paper's DL-Train grid and certifies by its
        margin; URDF robots sample uniformly (`learning.sampled`)."""
        return self.dh is not None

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

    @functools.cached_property
    def _bodies(self) -> tuple[np.ndarray, np.ndarray]:
        """(body, parent_body), each (n_links,) int: the rigid body of each link (the
        link itself when a joint moves it or it is a root, else its parent's body) and
        the body its body hangs from (-1 for a root's)."""
        body = np.arange(len(self.links))
        for i, link in enumerate(self.links):  # parents come before children
            if link.joint < 0 and link.parent >= 0 and not link.own_body:
                body[i] = body[link.parent]
        parent = np.array([-1 if lk.parent < 0 else body[lk.parent] for lk in self.links], int)
        return body, parent[body]

    def links_move_apart(self, link_a: int, link_b: int) -> bool:
        """True if the links can move relative to each other with a checkable pair: on
        different rigid bodies (links joined by fixed joints are one body) that are not
        adjacent (joined by a single joint). MoveIt's rule for pairs it never checks;
        each root of the tree is a body of its own (a D-H arm's base). A link with
        `own_body` (an attached object) moves apart from every link but its parent
        link and itself, as MoveIt checks an attached object against every link but
        the one that carries it."""
        for x, y in ((link_a, link_b), (link_b, link_a)):
            if self.links[x].own_body:
                return x != y and self.links[x].parent != y
        body, parent = self._bodies
        a, b = body[link_a], body[link_b]
        return bool(a != b and parent[a] != b and parent[b] != a)

    @property
    def n_collider_pairs(self) -> int:
        """Collider pairs checked over all of `pairs` (`collider_pairs` of each)."""
        return sum(len(self.collider_pairs(a, b)) for a, b in self.pairs)

    def collider_pairs(self, arm_a: str, arm_b: str) -> list[tuple[int, int]]:
        """Collider index pairs checked for the arm pair (arm_a, arm_b).

        Every collider of one arm against every collider of the other (for one arm
        against itself, each unordered pair once) that the robot's rule checks: for
        two of `filter_colliders`, the pairs in `filter_pairs` (MuJoCo's filter);
        otherwise those whose links move apart (`links_move_apart`: not one rigid
        body, not joined by one joint), minus the link pairs in `disabled`.
        """
        out = []
        for i, ci in enumerate(self.colliders):
            if ci.arm != arm_a:
                continue
            for j, cj in enumerate(self.colliders):
                if cj.arm != arm_b or (arm_a == arm_b and j <= i):
                    continue
                if self._checks(ci, cj):
                    out.append((i, j))
        return out

    def _checks(self, ci: Collider, cj: Collider) -> bool:
        """The one pair rule of `collider_pairs` for two colliders."""
        a, b = (ci.arm, ci.name), (cj.arm, cj.name)
        if a in self.filter_colliders and b in self.filter_colliders:
            return frozenset((a, b)) in self.filter_pairs
        if not self.links_move_apart(ci.link, cj.link):
            return False
        return frozenset((self.links[ci.link].name, self.links[cj.link].name)) not in self.disabled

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

    def select_pairs(self, pairs=None) -> tuple[tuple[str, str], ...]:
        """The arm pairs a caller asked for, in canonical form: None gives every pair
        of `robot.pairs`; `"arms"` the pairs of two different named arms (no arm
        against itself, nothing with the body or a scene, `OTHER_GROUPS`: the paper's
        arm-versus-arm check); otherwise a non-empty sequence of `("LF", "RF")` or `"LF-RF"` items,
        each one of `robot.pairs` (a bare `"LF-RF"` is one pair).

        Raises:
          ValueError: an empty selection, or an item that is not an arm pair of the
            robot (the message names it and lists the pairs).
        """
        if pairs is None:
            return self.pairs
        names = ", ".join("-".join(p) for p in self.pairs)
        if isinstance(pairs, str) and pairs == "arms":
            arm_pairs = tuple(
                p for p in self.pairs if p[0] != p[1] and not set(p) & set(OTHER_GROUPS)
            )
            if not arm_pairs:
                raise ValueError(f"pairs: 'arms': {self.name!r} has no pair of two arms ({names})")
            return arm_pairs
        items = [pairs] if isinstance(pairs, str) else list(pairs)
        if not items:
            raise ValueError(f"pairs: name at least one arm pair of {self.name!r} ({names})")
        out = []
        for item in items:
            try:
                out.append(self.pairs[self.pair_index(item)])
            except (KeyError, TypeError, AttributeError):
                raise ValueError(
                    f"pairs: {item!r} is not an arm pair of {self.name!r}; pairs: {names}"
                ) from None
        return tuple(out)

    def pair_index(self, pair: str | tuple[str, str]) -> int:
        """Index of an arm pair given as `("LF", "RF")` or `"LF-RF"`."""
        key = tuple(pair.split("-")) if isinstance(pair, str) else tuple(pair)
        for i, p in enumerate(self.pairs):
            if p == key:
                return i
        names = ", ".join("-".join(p) for p in self.pairs)
        raise KeyError(f"robot {self.name!r} has no arm pair {pair!r}; pairs: {names}")


def fingerprint_of(data: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON form of a parsed description (comments and
    formatting of the file do not change it)."""
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(canonical.encode()).hexdigest()


def pair_problem(pair, arm_names, colliders) -> str | None:
    """Why `pair` is not an arm pair to check, or None: the one pair rule of both readers.

    A pair names two different arms of `arm_names` (tuples of two strings), each
    carrying some of `colliders`. (`("A", "A")` self-collision pairs are added by the
    URDF reader itself, not given by the user.)
    """
    if not (
        isinstance(pair, (list, tuple)) and len(pair) == 2 and all(isinstance(s, str) for s in pair)
    ):
        return f"expected two arm names, got {pair!r}"
    for s in pair:
        if s not in arm_names:
            return f"unknown arm name {s!r}; arms are {list(arm_names)}"
    if pair[0] == pair[1]:
        return f"an arm pair needs two different arms, got {pair!r}"
    for s in pair:
        if not any(c.arm == s for c in colliders):
            return f"arm {s!r} has no colliders"
    return None


def joint_dtype(dtype) -> np.dtype:
    """The floating dtype joint values of `dtype` are checked in: the one dtype rule.

    Floating dtypes stay; integers (and NumPy's default for Python numbers) become
    float32.

    Raises:
      ValueError: complex, boolean, text or object values (a complex q would lose its
        imaginary part silently; booleans and text are not joint values).
    """
    dtype = np.dtype(dtype)
    if np.issubdtype(dtype, np.floating):
        return dtype
    if np.issubdtype(dtype, np.integer):
        return np.dtype(np.float32)
    raise ValueError(
        f"joint values must be real numbers (float or int, SI units), got dtype {dtype}"
    )
