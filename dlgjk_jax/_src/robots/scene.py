"""A world around the robot: static obstacles and carried objects, as colliders of it.

A `Scene` holds `Obstacle`s fixed in the world frame or in the robot's base frame (T0),
and `Attached` objects fixed to a link of the robot (MoveIt's AttachedCollisionObject,
with its touch links). `with_scene(robot, scene)` returns the robot with them, so that
every checker, path, motion and planning function, the guard and the view take a scene
by taking that robot:

- each obstacle is a root link of its own at its pose in T0, carrying one collider in
  the group `WORLD_GROUP`; a root is a rigid body of its own, so an obstacle is checked
  against every link of the robot, the base included;
- each attached object is a fixed link under its link (`Link.own_body`): it is checked
  against every other link and the obstacles, except the link that carries it and its
  `touch_links` (disabled pairs), MoveIt's rule;
- every group of the robot is paired with `WORLD_GROUP` and `ATTACHED_GROUP`, and those
  two with each other, wherever a collider pair is left to check.

Shapes become convex point sets that contain them, as the robot's collision elements
do (`shape_points`: a box exactly, spheres, cylinders, capsules and cones circumscribed;
a mesh obstacle by its bounded hull or by convex pieces whose union contains it, read
by `checking.scene_files`), each with what it adds to its shape (`shape_collider`).
Lengths in metres, angles in radians.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ..geometry import hull
from .types import SCENE_GROUPS, Collider, Link, Robot, RobotFileError, fingerprint_of

WORLD_GROUP, ATTACHED_GROUP = SCENE_GROUPS
"""The groups of a scene's obstacles ("world") and of the objects attached to the
robot's links ("attached")."""
FRAMES = ("world", "base")
"""Where an obstacle's pose is given: the world frame (the robot's base is at
`Scene.base_pose` in it), or the robot's base frame T0."""


@dataclasses.dataclass(frozen=True, eq=False)
class Obstacle:
    """A static convex obstacle."""

    name: str
    points: np.ndarray
    """(n, 3) vertices whose convex hull contains the obstacle, in its own frame, metres."""
    pose: np.ndarray
    """(4, 4) its frame in `frame`, metres."""
    frame: str = "world"
    """One of `FRAMES`."""
    added_m: float = 0.0
    """How much `points`' hull adds to the obstacle, metres (`Collider.added_m`)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Attached:
    """A convex object carried by a link of the robot (a grasped box, a tool)."""

    name: str
    points: np.ndarray
    """(n, 3) vertices whose convex hull contains the object, in its own frame, metres."""
    link: str
    """The link that carries it (a link of `Robot.links`)."""
    pose: np.ndarray
    """(4, 4) its frame in the link's frame, metres."""
    touch_links: tuple[str, ...] = ()
    """Links it may touch (the gripper's fingers): never checked against it."""
    added_m: float = 0.0
    """How much `points`' hull adds to the object, metres (`Collider.added_m`)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """Obstacles and attached objects around one robot."""

    obstacles: tuple[Obstacle, ...] = ()
    attached: tuple[Attached, ...] = ()
    base_pose: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    """(4, 4) the robot's base frame T0 in the world frame, metres."""
    source: str = ""
    """The file it was read from ("" when built in Python)."""


def pose_matrix(xyz=(0.0, 0.0, 0.0), rpy=None, quat=None) -> np.ndarray:
    """(4, 4) a pose from a translation (metres) and either roll-pitch-yaw (radians,
    URDF's fixed-axis x-y-z) or a quaternion `(x, y, z, w)` (ROS order, normalised here).

    Raises:
      ValueError: non-finite or out-of-range numbers, both or a zero quaternion.
    """
    out = np.eye(4)
    out[:3, 3] = hull.check_lengths(xyz, "pose xyz").reshape(3)
    if rpy is not None and quat is not None:
        raise ValueError("a pose takes rpy or quat, not both")
    if quat is not None:
        x, y, z, w = np.asarray(quat, np.float64).reshape(4)
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        if not (np.isfinite(norm) and norm > 1e-9):
            raise ValueError(f"pose quat must be a non-zero finite quaternion, got {quat}")
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        out[:3, :3] = [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    elif rpy is not None:
        r, p, y = np.asarray(rpy, np.float64).reshape(3)
        if not np.all(np.isfinite([r, p, y])):
            raise ValueError(f"pose rpy must be finite, got {rpy}")
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        out[:3, :3] = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    return out


SHAPES = ("box", "sphere", "cylinder", "capsule", "cone", "points")
"""Shape kinds of `shape_points` (meshes are read by `urdf_geometry`, then `points`)."""


def shape_points(kind: str, size, *, max_vertices: int = hull.MAX_VERTICES) -> np.ndarray:
    """(n, 3) vertices whose convex hull contains the shape, centred at its frame, metres;
    a solid (`hull.check_solid`: the checker needs volume). `shape_collider`'s first part.

    Args:
      kind: "box" (size: 3 edge lengths), "sphere" (radius), "cylinder", "capsule" and
        "cone" (radius, length, along z: a capsule's length is its cylinder's; a cone's
        base is at -length/2), or "points" ((n, 3) points, their bounded hull).
      size: as above, metres.

    Raises:
      ValueError: an unknown kind, sizes that are not positive finite lengths, or a
        shape too thin to have volume.
    """
    return shape_collider(kind, size, max_vertices=max_vertices)[0]


def shape_collider(kind: str, size, *, max_vertices: int = hull.MAX_VERTICES):
    """((n, 3) vertices, added metres): `shape_points`' vertices and the largest
    distance of a point of their hull from the shape (`Collider.added_m`): 0 for a box,
    a cylinder's prism `r (1 / cos(pi / sides) - 1)`, a polytope's farthest vertex from
    a sphere or capsule, for a cone the farthest prism vertex from the cone, for points
    `hull.containing_hull`'s distance. Arguments and errors as `shape_points`'."""
    points, added = _shape_points(kind, size, max_vertices)
    hull.check_solid(points)
    return points, float(added)


def _shape_points(kind: str, size, max_vertices: int) -> tuple[np.ndarray, float]:
    size = np.asarray(size, np.float64)
    if kind == "box":
        return hull.box_points(size.reshape(3)), 0.0
    if kind == "sphere":
        radius = float(size.reshape(()))
        points = hull.sphere_points(radius, max_vertices=max_vertices)
        return points, np.linalg.norm(points, axis=1).max() - radius
    if kind in ("cylinder", "cone"):  # a cone lies inside its cylinder
        radius, length = (float(x) for x in size.reshape(2))
        sides = hull.cylinder_sides(max_vertices)
        points = hull.cylinder_points(radius, length, sides=sides)
        if kind == "cone":
            return points, _cone_added(radius, length, radius / np.cos(np.pi / sides))
        return points, radius * (1 / np.cos(np.pi / sides) - 1)
    if kind == "capsule":
        radius, length = size.reshape(2)
        ball = hull.sphere_points(float(radius), max_vertices=max(max_vertices // 2, 8))
        hull.check_lengths(length, "capsule length")
        if not length > 0:
            raise ValueError(f"capsule length must be positive, got {length}")
        ends = np.concatenate([ball - [0, 0, length / 2], ball + [0, 0, length / 2]])
        points = hull.bounded_hull(ends, max_vertices=max_vertices)
        axial = np.clip(points[:, 2], -length / 2, length / 2)
        off_axis = np.hypot(np.hypot(points[:, 0], points[:, 1]), points[:, 2] - axial)
        return points, max(float(off_axis.max() - radius), 0.0)
    if kind == "points":
        points = hull.check_lengths(size, "points").reshape(-1, 3)
        hull.check_solid(points)
        return hull.containing_hull(points, max_vertices=max_vertices)
    raise ValueError(f"unknown shape {kind!r}; shapes: {', '.join(SHAPES)}")


def _cone_added(radius: float, length: float, rho: float) -> float:
    """Metres: the largest distance from the solid cone (base radius `radius` at
    z = -length/2, apex at +length/2) of its prism's vertices (at distance `rho` from
    the axis, z = +-length/2): in the (distance from the axis, z) half-plane the cone
    is the triangle (0, -l/2), (r, -l/2), (0, l/2), the vertices (rho, +-l/2)."""
    tri = np.array([[0.0, -length / 2], [radius, -length / 2], [0.0, length / 2]])

    def to_segment(p, a, b):
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        return float(np.linalg.norm(p - (a + t * (b - a))))

    far = 0.0
    for z in (-length / 2, length / 2):
        p = np.array([rho, z])
        far = max(far, min(to_segment(p, tri[i], tri[(i + 1) % 3]) for i in range(3)))
    return far


def with_scene(robot: Robot, scene: Scene) -> Robot:
    """The robot with the scene's obstacles and attached objects as colliders (see the
    module docstring); its fingerprint covers the scene.

    Raises:
      RobotFileError: a name used twice, an obstacle frame not in `FRAMES`, an attached
        object's link or touch link that is not in the robot's link tree, or a group
        name the robot already uses; the message names the object and the scene file.
    """
    where = scene.source or "scene"
    for group in (WORLD_GROUP, ATTACHED_GROUP):
        if group in robot.arm_names:
            raise RobotFileError(f"{where}: robot {robot.name!r} already has a group {group!r}")
    links, colliders = list(robot.links), list(robot.colliders)
    seen = {link.name for link in robot.links}
    _add_obstacles(scene, links, colliders, seen, where)
    disabled = set(robot.disabled) | _add_attached(robot, scene, links, colliders, seen, where)
    present = ((WORLD_GROUP, scene.obstacles), (ATTACHED_GROUP, scene.attached))
    groups = [g for g, items in present if items]
    out = dataclasses.replace(
        robot, links=tuple(links), colliders=tuple(colliders),
        arm_names=robot.arm_names + tuple(groups), disabled=frozenset(disabled),
    )  # fmt: skip
    pairs = list(robot.pairs) + _scene_pairs(robot.arm_names, groups)
    pairs = [(a, b) for a, b in pairs if out.collider_pairs(a, b)]
    content = {"robot": robot.fingerprint, "scene": _scene_content(scene), "pairs": pairs}
    return dataclasses.replace(
        out, pairs=tuple(pairs), fingerprint=fingerprint_of(content),
        scene_base=robot.scene_base or robot.fingerprint,
    )  # fmt: skip


def _add_obstacles(scene: Scene, links: list, colliders: list, seen: set, where: str) -> None:
    """Appends each obstacle as a root link at its pose in T0 and its collider."""
    to_base = np.linalg.inv(np.asarray(scene.base_pose, np.float64))
    for k, obstacle in enumerate(scene.obstacles):
        if obstacle.frame not in FRAMES:
            raise RobotFileError(
                f"{where}: obstacle {obstacle.name!r}: frame must be one of {FRAMES}, "
                f"got {obstacle.frame!r}"
            )
        pose = obstacle.pose if obstacle.frame == "base" else to_base @ obstacle.pose
        name = _new_name(f"{WORLD_GROUP}/{obstacle.name}", seen, where)
        links.append(Link(name, -1, np.asarray(pose, np.float64), np.array([1.0, 0, 0]), -1))
        colliders.append(Collider(WORLD_GROUP, k, obstacle.name, obstacle.points, len(links) - 1,
                                  float(obstacle.added_m)))  # fmt: skip


def _add_attached(robot, scene, links: list, colliders: list, seen: set, where: str) -> set:
    """Appends each attached object as a fixed link of its own body under its link, and
    its collider; returns the disabled link pairs of its touch links."""
    disabled = set()
    names = [link.name for link in robot.links]
    for k, item in enumerate(scene.attached):
        carrier = _tree_link(robot, names, item.link, f"{where}: attached {item.name!r}: link")
        name = _new_name(f"{ATTACHED_GROUP}/{item.name}", seen, where)
        origin = np.asarray(item.pose, np.float64)
        links.append(Link(name, carrier, origin, np.array([1.0, 0, 0]), -1, own_body=True))
        colliders.append(Collider(ATTACHED_GROUP, k, item.name, item.points, len(links) - 1,
                                  float(item.added_m)))  # fmt: skip
        for touch in item.touch_links:
            _tree_link(robot, names, touch, f"{where}: attached {item.name!r}: touch link")
            disabled.add(frozenset((name, touch)))
    return disabled


def _scene_pairs(robot_groups: Sequence[str], groups: Sequence[str]) -> list[tuple[str, str]]:
    """Every robot group against each scene group, then the scene groups together."""
    out = [(g, s) for s in groups for g in robot_groups]
    if ATTACHED_GROUP in groups:
        out += [(ATTACHED_GROUP, WORLD_GROUP)] if WORLD_GROUP in groups else []
        out += [(ATTACHED_GROUP, ATTACHED_GROUP)]
    return out


def _tree_link(robot: Robot, names: list[str], link: str, where: str) -> int:
    if link not in names:
        raise RobotFileError(
            f"{where} {link!r} is not in robot {robot.name!r}'s link tree (the links that "
            f"carry colliders and their ancestors)"
        )
    return names.index(link)


def _new_name(name: str, seen: set[str], where: str) -> str:
    if name in seen:
        raise RobotFileError(f"{where}: the name {name.split('/', 1)[1]!r} is used twice")
    seen.add(name)
    return name


def _scene_content(scene: Scene) -> dict:
    """A scene as it enters the robot's fingerprint."""
    return {
        "base_pose": np.asarray(scene.base_pose).tolist(),
        "obstacles": [
            [o.name, o.frame, o.pose.tolist(), o.points.tolist()] for o in scene.obstacles
        ],
        "attached": [
            [a.name, a.link, a.pose.tolist(), a.points.tolist(), sorted(a.touch_links)]
            for a in scene.attached
        ],
    }
