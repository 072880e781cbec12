"""URDF robots: their tree, their collision elements, and `Robot`s built from them.

`urdf_colliders` reads a URDF with yourdfpy and turns every `<collision>` element of
every link into a convex point set in that link's frame (`urdf_geometry.py`: URDF's
primitives as circumscribed polytopes, meshes loaded with trimesh and simplified by
`hull.bounded_hull`, which never shrinks a shape; `package://` resolution). The
`<origin>` of the collision element is applied last (a rigid motion keeps
containment). Lengths in metres (URDF's unit).

`robot_from_urdf` (also `dlgjk_jax.load_robot("x.urdf", arms=...)`) builds a `Robot`:
the links that carry colliders of the named arms and their ancestors become the link
tree (URDF's joint model; revolute, continuous, prismatic, fixed and mimic joints), the
movable joints among them become q, and an SRDF's `<disable_collisions>` remove
link pairs.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from ..geometry import hull
from .types import BODY_GROUP, Collider, Link, Robot, RobotFileError, fingerprint_of
from .urdf_arms import arm_groups, warn_unclaimed
from .urdf_geometry import TOLERANCE_M, Shapes, geometry_points
from .urdf_pairs import completed_pairs, read_srdf_disabled, requested_pairs, whole_robot
from .urdf_tree import read_urdf


class LinkCollider(NamedTuple):
    """One convex collider of a URDF link."""

    link: str
    """Name of the link it is attached to."""
    name: str
    """The collision element's name, or `"LINK/collision[i]"` when unnamed."""
    points: np.ndarray
    """(n, 3) float64 vertices in the link frame, metres, n <= max_vertices."""
    added_m: float = 0.0
    """Largest distance of a point of the collider from the element it contains, metres."""


def urdf_colliders(
    path,
    *,
    package_dirs: Mapping[str, str] | Sequence[str] | None = None,
    max_vertices: int = hull.MAX_VERTICES,
    geometry: str = "hull",
    geometry_tolerance: float = TOLERANCE_M,
) -> list[LinkCollider]:
    """Every collision element of a URDF as a bounded convex collider.

    Args:
      path: the `.urdf` file.
      package_dirs: where `package://PKG/rest` meshes live: a mapping `{PKG: folder}`
        (the file is `folder/rest`) or a list of folders that contain `PKG/`.
      max_vertices: vertex bound of every collider (see `hull.bounded_hull`).

    Returns:
      `LinkCollider`s in the file's link order.

    Raises:
      RobotFileError: the file is missing, not well-formed or has no collision
        elements, or a collision element names a mesh that cannot be found or read;
        the message names the file and the link.
    """
    path = pathlib.Path(path)
    shapes = Shapes(max_vertices, geometry, geometry_tolerance).check()
    return _model_colliders(read_urdf(path), path, package_dirs, shapes)


def _model_colliders(
    model, path: pathlib.Path, package_dirs, shapes: Shapes, links=None
) -> list[LinkCollider]:
    """`urdf_colliders` of an already parsed yourdfpy model of the file `path`, for the
    links named in `links` only (default: all; meshes of other links are not read)."""
    out = []
    for link in model.robot.links:
        if links is not None and link.name not in links:
            continue
        for i, col in enumerate(link.collisions):
            where = f"{path}: link {link.name!r} collision[{i}]"
            name = col.name or f"{link.name}/collision[{i}]"
            pieces = geometry_points(col.geometry, where, path.parent, package_dirs, shapes)
            origin = _pose(col.origin, f"{where}: <origin>")
            for k, (local, added) in enumerate(pieces):
                points = local @ origin[:3, :3].T + origin[:3, 3]
                piece = name if len(pieces) == 1 else f"{name}#{k}"
                out.append(LinkCollider(link.name, piece, points, added))
    if not out:
        raise RobotFileError(f"{path}: no <collision> elements: nothing to check")
    return out


def robot_from_urdf(
    path,
    *,
    arms: Mapping[str, str | Sequence[str]],
    pairs: Sequence[tuple[str, str]] | str | None = None,
    srdf=None,
    package_dirs: Mapping[str, str] | Sequence[str] | None = None,
    self_collision: bool | None = None,
    max_vertices: int = hull.MAX_VERTICES,
    geometry: str = "hull",
    geometry_tolerance: float = TOLERANCE_M,
    name: str | None = None,
) -> Robot:
    """A `Robot` from a URDF file: arms are named groups of links.

    Args:
      path: the `.urdf` file.
      arms: `{arm name: link name pattern or list of patterns}` (shell-style, as
        `fnmatch`: `"left_*"`); a link may belong to one arm only. Links without
        collision elements are ignored; every arm needs at least one collider. The
        name `BODY_GROUP` ("body") is taken.
      pairs: what is checked.
        - None (default), the whole robot: the collision links outside every arm
          form the `BODY_GROUP`, and every pair of groups is checked, each group
          against itself too. Within each, the collider pairs whose links move apart
          (`Robot.links_move_apart`: not one rigid body, not joined by one joint)
          are checked, minus the SRDF's: MoveIt's semantics. Pairs with no such
          collider pair are left out.
        - `"arms"`: arm against arm only (the paper's check): every pair of
          different named arms; links outside every arm are not loaded, and joints
          that move only them are not in q.
        - a list of group pairs, e.g. `[("left", "right"), ("left", "body")]`
          (naming "body" builds the body group).
      srdf: optional SRDF file; its `<disable_collisions link1 link2>` pairs are not
        checked (MoveIt writes "Never" for pairs it never saw colliding in sampling:
        a disabled pair is the caller's decision, not a checked one).
      package_dirs: where `package://` meshes live (see `urdf_colliders`).
      self_collision: also check each group against itself (`("A", "A")` pairs).
        Default: True for the whole robot, False for `"arms"` or a list.
      max_vertices: vertex bound of every collider (`hull.containing_hull`).
      geometry: how meshes become colliders: `"hull"` (default): one containing hull
        each; `"auto"`: one hull, or, where it adds more than `geometry_tolerance`,
        convex pieces whose union contains the mesh (`geometry/decompose.py`, with
        the proof); `"decomposed"`: always the pieces that add least. Pieces make
        loading slower and multiply the collider pairs (Talos: 11 s and 3,866 pairs
        with "auto", against 1.1 s and 883).
      geometry_tolerance: metres, for `"auto"` (default 2 mm).
      name: robot name (default: the URDF's `<robot name>`).

    Returns:
      The `Robot`; q holds the movable, non-mimic joints that move its colliders, in
      the URDF's joint order, SI units; continuous joints have limits (-inf, inf).

    Raises:
      RobotFileError: a malformed file, unknown links in the SRDF, an arm without
        colliders or a link in two arms, an arm named "body", unsupported joint
        types (floating, planar), a requested pair with nothing to check; the
        message names the file and the element.
    """
    path = pathlib.Path(path)
    model = read_urdf(path)
    robot = model.robot
    by_child = {j.child: j for j in robot.joints}
    link_names = [link.name for link in robot.links]
    whole = whole_robot(path, arms, pairs)
    group = arm_groups(path, link_names, arms)
    if whole:
        body = [k.name for k in robot.links if k.collisions and k.name not in group]
        group.update(dict.fromkeys(body, BODY_GROUP))
    else:
        warn_unclaimed(path, robot, group)
    shapes = Shapes(max_vertices, geometry, geometry_tolerance)
    mine = _model_colliders(model, path, package_dirs, shapes.check(), links=set(group))
    _check_arms_have_colliders(path, arms, group, mine)
    order = _link_order([c.link for c in mine], by_child, link_names)
    q_joints = _movable_joints(path, robot, [by_child[n] for n in order if n in by_child])
    types = [j.type for j in q_joints]  # revolute, continuous or prismatic: Robot's names
    limits = [_limits(j, path) for j in q_joints]
    lower, upper = [lo for lo, _ in limits], [hi for _, hi in limits]
    index = {n: i for i, n in enumerate(order)}
    q_index = {j.name: i for i, j in enumerate(q_joints)}
    links = [_tree_link(path, n, by_child.get(n), index, q_index) for n in order]

    arm_names = tuple(arms) + ((BODY_GROUP,) if BODY_GROUP in group.values() else ())
    colliders = _arm_colliders(mine, group, index, arm_names)
    asked = None if pairs is None or pairs == "arms" else pairs
    pairs = requested_pairs(path, tuple(arms) if not whole else arm_names, colliders, asked)
    disabled = read_srdf_disabled(srdf, set(link_names)) if srdf else frozenset()
    content = {
        "urdf": path.name,
        "links": [_link_content(lk) for lk in links],
        "joints": [
            [j.name, t, lo, hi] for j, t, lo, hi in zip(q_joints, types, lower, upper, strict=True)
        ],
        "colliders": [[c.arm, c.link, c.name, c.points.tolist()] for c in colliders],
        "disabled": sorted(sorted(d) for d in disabled),
    }
    robot_out = Robot(
        name=name or robot.name,
        source=str(path),
        fingerprint="",
        arm_names=arm_names,
        joint_names=tuple(j.name for j in q_joints),
        joint_types=tuple(types),
        lower=np.array(lower, float),
        upper=np.array(upper, float),
        step=np.zeros(len(q_joints)),
        links=tuple(links),
        pairs=tuple(pairs),
        colliders=tuple(colliders),
        disabled=disabled,
    )
    generated = whole and asked is None
    if self_collision is None:
        self_collision = generated
    pairs = completed_pairs(path, robot_out, pairs, self_collision, generated)
    fingerprint = fingerprint_of({**content, "pairs": pairs})
    return dataclasses.replace(robot_out, pairs=tuple(pairs), fingerprint=fingerprint)


def _check_arms_have_colliders(path, arms, group, mine) -> None:
    """Refuse an arm none of whose links has a collision element (`mine`: the colliders)."""
    for arm in arms:
        if not any(group[c.link] == arm for c in mine):
            raise RobotFileError(f"{path}: arms[{arm!r}]: its links have no collision elements")


def _arm_colliders(mine, group, index, arms) -> list[Collider]:
    """`Collider`s of the link colliders `mine` (file order), numbered within each arm;
    `index`: link name -> its index in the link tree."""
    per_arm = {arm: 0 for arm in arms}
    colliders = []
    for c in mine:
        arm = group[c.link]
        colliders.append(Collider(arm, per_arm[arm], c.name, c.points, index[c.link], c.added_m))
        per_arm[arm] += 1
    return colliders


def _link_content(lk: Link) -> list:
    """A tree link as it enters the robot's fingerprint."""
    return [lk.name, lk.parent, lk.origin.tolist(), lk.axis.tolist(), lk.joint, lk.prismatic,
            lk.scale, lk.offset]  # fmt: skip


def _link_order(collider_links: list[str], by_child, link_names: list[str]) -> list[str]:
    """The colliders' links and their ancestors, parents first (URDF order breaks ties)."""
    needed = set()
    for link in collider_links:
        while link not in needed:
            needed.add(link)
            if link not in by_child:
                break
            link = by_child[link].parent
    return sorted(needed, key=lambda n: (_depth(n, by_child), link_names.index(n)))


def _movable_joints(path, robot, joints) -> list:
    """The joints that make q: movable, not mimic, on the tree or the source of a mimic
    joint on it, in the URDF's order."""
    by_name = {j.name: j for j in robot.joints}
    sources = {j.mimic.joint for j in joints if j.type != "fixed" and j.mimic is not None}
    for src in sources:
        if src not in by_name or by_name[src].mimic is not None or by_name[src].type == "fixed":
            raise RobotFileError(f"{path}: mimic joint source {src!r} is not a movable joint")
    for joint in joints + [by_name[src] for src in sources]:
        _check_type(joint, path)
    return [
        j
        for j in robot.joints
        if j.type != "fixed" and (j.mimic is None) and (j in joints or j.name in sources)
    ]


def _tree_link(path, name: str, joint, index: dict, q_index: dict) -> Link:
    """The `Link` of URDF link `name`, moved by `joint` (None: the root, the base T0)."""
    if joint is None:
        return Link(name, -1, np.eye(4), np.array([1.0, 0, 0]), -1)
    origin = _pose(joint.origin, f"{path}: joint {joint.name!r}: <origin>")
    if joint.type == "fixed":
        return Link(name, index[joint.parent], origin, np.array([1.0, 0, 0]), -1)
    scale, offset, source = 1.0, 0.0, joint.name
    if joint.mimic is not None:
        source = joint.mimic.joint
        where = f"{path}: joint {joint.name!r}: <mimic>"
        scale = _number(joint.mimic.multiplier, 1.0, f"{where} multiplier")
        offset = _number(joint.mimic.offset, 0.0, f"{where} offset")
    return Link(
        name,
        index[joint.parent],
        origin,
        _axis(joint, path),
        q_index[source],
        prismatic=joint.type == "prismatic",
        scale=scale,
        offset=offset,
    )


def _depth(link: str, by_child) -> int:
    depth = 0
    while link in by_child:
        link = by_child[link].parent
        depth += 1
    return depth


def _pose(origin, where: str) -> np.ndarray:
    """(4, 4) float64 transform of an `<origin>` (identity when absent), metres; its
    numbers finite and within `hull.MAX_LENGTH_M`."""
    if origin is None:
        return np.eye(4)
    try:
        return hull.check_lengths(origin, where).reshape(4, 4)
    except ValueError as err:
        raise RobotFileError(str(err)) from None


def _number(value, default: float, where: str) -> float:
    """A finite float attribute (`default` when absent)."""
    value = default if value is None else float(value)
    if not np.isfinite(value):
        raise RobotFileError(f"{where} must be a finite number, got {value!r}")
    return value


def _check_type(joint, path) -> None:
    if joint.type not in ("revolute", "continuous", "prismatic", "fixed"):
        raise RobotFileError(f"{path}: joint {joint.name!r}: type {joint.type!r} is not supported")


def _axis(joint, path) -> np.ndarray:
    """(3,) unit axis of a joint (URDF's default x; a fixed joint's axis is unused)."""
    if joint.type == "fixed" or joint.axis is None:
        return np.array([1.0, 0, 0])
    axis = np.asarray(joint.axis, float)
    if not np.all(np.isfinite(axis)):
        raise RobotFileError(f"{path}: joint {joint.name!r}: axis must be finite, got {axis}")
    if not np.linalg.norm(axis) > 0:
        raise RobotFileError(f"{path}: joint {joint.name!r}: axis must be non-zero")
    return axis / np.linalg.norm(axis)


def _limits(joint, path) -> tuple[float, float]:
    """(lower, upper) of a movable joint: -inf, inf for continuous ones. A `<limit>`
    without `lower` or `upper` reads them as 0, as urdfdom and Pinocchio do (the URDF
    specification's default): such a joint is checked at 0 only, and other values are
    out of its limits."""
    if joint.type == "continuous":
        return -np.inf, np.inf
    limit = joint.limit
    if limit is None:
        raise RobotFileError(f"{path}: joint {joint.name!r}: a {joint.type} joint needs <limit>")
    where = f"{path}: joint {joint.name!r}: <limit>"
    lo, hi = (
        _number(limit.lower, 0.0, f"{where} lower"),
        _number(limit.upper, 0.0, f"{where} upper"),
    )
    if not lo <= hi:
        raise RobotFileError(f"{path}: joint {joint.name!r}: lower limit {lo} exceeds upper {hi}")
    return lo, hi
