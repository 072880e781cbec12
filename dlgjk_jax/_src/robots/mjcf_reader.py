"""MJCF robots: a MuJoCo model, compiled by MuJoCo itself, as a `Robot`.

`robot_from_mjcf` (also `dlgjk_jax.load_robot("scene.xml", arms=...)`) reads an MJCF
file with `mujoco.MjModel.from_xml_path`, MuJoCo's own compiler, so defaults,
includes, compiler angles and mesh assets mean what they mean in MuJoCo. Then:

- Bodies and their hinge and slide joints become the link tree. A body's frame is its
  parent's times its compiled `(pos, quat)`; each of its joints in turn rotates about,
  or slides along, its axis through its anchor (`Link.origin` moves to the anchor,
  `Link.post` back), by `qpos - qpos0`, as `mj_kinematics` does (`Link.offset` is
  `-qpos0`, the joint's `ref`).
- The geoms MuJoCo would collide (`mjcf_pairs.geom_pairs`) become colliders that
  contain them: boxes exactly; spheres, capsules, cylinders and ellipsoids as
  containing polytopes (`scene.shape_collider`; an ellipsoid is the sphere polytope
  scaled by its radii, which contains it because a linear map keeps containment);
  meshes from the vertices MuJoCo compiled (`mesh_vert`, in the geom's frame), as one
  containing hull or as pieces (`urdf_geometry.mesh_pieces`). The hull of `mesh_vert`
  contains MuJoCo's own collision hull of the mesh (a subset of those vertices).
- The collider pairs checked are MuJoCo's (`Robot.filter_pairs`), within the group
  pairs asked for; arms are body-name patterns, as links are for URDF.

A geom MuJoCo would collide is never dropped: a plane, height field or SDF among them,
or a ball or free joint that moves one, is an error naming the file and the element.
Margins, gaps and solver parameters are contact dynamics, not geometry: they are not
read. Equality constraints between joints are not read either: each joint is checked
at the value given. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Mapping, Sequence

import numpy as np

from ..geometry import hull
from .mjcf_pairs import GEOM_TYPES, geom_pairs
from .scene import shape_collider
from .types import BODY_GROUP, Collider, Link, Robot, RobotFileError, fingerprint_of
from .urdf_arms import arm_groups
from .urdf_geometry import TOLERANCE_M, Shapes, mesh_pieces
from .urdf_pairs import completed_pairs, requested_pairs, whole_robot

_JOINT_TYPES = ("free", "ball", "slide", "hinge")
"""`mjtJoint` names by value."""


def compile_mjcf(path) -> object:
    """The `mujoco.MjModel` MuJoCo compiles from an MJCF file.

    Raises:
      RobotFileError: no such file, or MuJoCo's compiler refuses it (its first line).
      ImportError: MuJoCo (the `mujoco` extra) is not installed.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise RobotFileError(f"{path}: no such MJCF file")
    try:
        import mujoco
    except ImportError as err:
        raise ImportError(
            f"{path}: reading MJCF needs MuJoCo: pip install 'dlgjk_jax[mujoco]'"
        ) from err
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:
        lines = [s for s in str(err).strip().splitlines() if s.strip()]
        raise RobotFileError(f"{path}: MuJoCo cannot compile it: {' '.join(lines[:2])}") from err


def mjcf_robot(path: pathlib.Path, options: dict) -> Robot:
    """An MJCF file's robot (`robot_from_mjcf`) from `load_robot`'s file options; SRDF
    and package folders are URDF's, and arms are required."""
    urdf_only = sorted(k for k in ("srdf", "package_dirs") if options.get(k))
    if urdf_only:
        raise RobotFileError(f"{path}: options {urdf_only} apply to URDF robots only")
    options = {k: v for k, v in options.items() if k not in ("srdf", "package_dirs")}
    if options.get("arms") is None:
        raise RobotFileError(
            f"{path}: an MJCF robot needs arms (body-name patterns), e.g. "
            f"arms={{'left': 'left_*', 'right': 'right_*'}} (--arms left=left_*,right=right_*)"
        )
    return robot_from_mjcf(path, **options)


def robot_from_mjcf(
    path,
    *,
    arms: Mapping[str, str | Sequence[str]],
    pairs: Sequence[tuple[str, str]] | str | None = None,
    self_collision: bool | None = None,
    max_vertices: int = hull.MAX_VERTICES,
    geometry: str = "hull",
    geometry_tolerance: float = TOLERANCE_M,
    name: str | None = None,
) -> Robot:
    """A `Robot` from an MJCF file: arms are named groups of bodies.

    Args:
      path: the MJCF file (`.xml`).
      arms: `{arm name: body name pattern or list of patterns}` (shell-style:
        `"left_*"`), each body in one arm at most; the name "body" is taken.
      pairs: as `robot_from_urdf`'s: None (default), the whole robot, with the bodies
        outside every arm as the group "body"; `"arms"`, arm against arm only; or a
        list of group pairs. Within each, the geom pairs MuJoCo tests.
      self_collision: also check each group against itself (default: True for the
        whole robot, False otherwise); MuJoCo's filter still applies.
      max_vertices, geometry, geometry_tolerance: how shapes become colliders, as for
        `robot_from_urdf`.
      name: robot name (default: the model's name).

    Returns:
      The `Robot`; q holds the hinge and slide joints that move its colliders, in
      MuJoCo's joint order; a hinge without limits is continuous.

    Raises:
      RobotFileError: MuJoCo refuses the file; a ball or free joint moves a checked
        geom; a checked geom is a plane, height field or SDF; a slide joint without a
        range; arms that match no body or have no checked geom; the message names the
        file and the element.
    """
    path = pathlib.Path(path)
    model = compile_mjcf(path)
    shapes = Shapes(max_vertices, geometry, geometry_tolerance).check()
    bodies = [_name(model.body(b).name, f"body{b}") for b in range(model.nbody)]
    whole = whole_robot(path, arms, pairs)
    group = arm_groups(path, bodies, arms, noun="body")
    tested = geom_pairs(model)
    geoms = sorted({g for p in tested for g in p})
    if whole:
        group.update({bodies[model.geom_bodyid[g]]: BODY_GROUP for g in geoms
                      if bodies[model.geom_bodyid[g]] not in group})  # fmt: skip
    geoms = [g for g in geoms if bodies[model.geom_bodyid[g]] in group]
    links, body_link, q_joints = _link_tree(path, model, bodies, geoms)
    arm_names = tuple(arms) + ((BODY_GROUP,) if BODY_GROUP in group.values() else ())
    colliders, pieces = _colliders(path, model, bodies, geoms, group, body_link, shapes)
    for arm in arms:
        if not any(c.arm == arm for c in colliders):
            raise RobotFileError(f"{path}: arms[{arm!r}]: its bodies have no geom MuJoCo collides")
    kept = set(geoms)
    filtered = frozenset(
        frozenset((a, b)) for g1, g2 in tested if g1 in kept and g2 in kept
        for a in pieces[g1] for b in pieces[g2]
    )  # fmt: skip
    own = frozenset(key for keys in pieces.values() for key in keys)
    asked = None if pairs is None or pairs == "arms" else pairs
    pairs = requested_pairs(path, tuple(arms) if not whole else arm_names, colliders, asked)
    joints = [_joint_row(path, model, j) for j in q_joints]
    robot = Robot(
        name=name or _name(bytes(model.names).split(b"\0", 1)[0].decode(), path.stem),
        source=str(path),
        fingerprint="",
        arm_names=arm_names,
        joint_names=tuple(r[0] for r in joints),
        joint_types=tuple(r[1] for r in joints),
        lower=np.array([r[2] for r in joints], float),
        upper=np.array([r[3] for r in joints], float),
        step=np.zeros(len(joints)),
        links=tuple(links),
        pairs=tuple(pairs),
        colliders=tuple(colliders),
        filter_colliders=own,
        filter_pairs=filtered,
    )
    generated = whole and asked is None
    self_collision = generated if self_collision is None else self_collision
    pairs = completed_pairs(path, robot, pairs, self_collision, generated)
    content = {
        "mjcf": path.name,
        "links": [_link_content(lk) for lk in links],
        "joints": joints,
        "colliders": [[c.arm, c.link, c.name, c.points.tolist()] for c in colliders],
        "filter": sorted(sorted(f"{a}/{n}" for a, n in p) for p in filtered),
        "pairs": pairs,
    }
    return dataclasses.replace(robot, pairs=tuple(pairs), fingerprint=fingerprint_of(content))


def _name(name: str, default: str) -> str:
    return name if name else default


def _link_tree(path, model, bodies, geoms) -> tuple[list[Link], dict[int, int], list[int]]:
    """(links, {body: index of the link whose frame is the body's}, q's joint ids): the
    bodies of `geoms` and their ancestors, parents first, the world body the root."""
    needed = set()
    for g in geoms:
        b = int(model.geom_bodyid[g])
        while b not in needed:
            needed.add(b)
            b = int(model.body_parentid[b])
    q_joints = [j for b in sorted(needed) for j in _body_joints(model, b)]
    q_index = {j: i for i, j in enumerate(q_joints)}
    links = [Link(bodies[0], -1, np.eye(4), np.array([1.0, 0, 0]), -1)]
    body_link = {0: 0}
    for b in sorted(needed - {0}):  # MuJoCo numbers a body after its parent
        parent, origin = body_link[int(model.body_parentid[b])], _pose(path, model, bodies, b)
        joints = _body_joints(model, b)
        for k, j in enumerate(joints):
            kind = _JOINT_TYPES[model.jnt_type[j]]
            if kind not in ("hinge", "slide"):
                raise RobotFileError(
                    f"{path}: joint {_joint_name(model, j)!r} of body {bodies[b]!r}: a {kind} "
                    f"joint moves a geom MuJoCo collides; only hinge and slide joints are "
                    f"supported (give the body fixed, or its geoms contype=0 conaffinity=0)"
                )
            where = f"{path}: joint {_joint_name(model, j)!r}"
            anchor = _transform(model.jnt_pos[j], (1.0, 0, 0, 0), where)
            back = _transform(-model.jnt_pos[j], (1.0, 0, 0, 0), where)
            axis = np.asarray(model.jnt_axis[j], float)
            if not (np.all(np.isfinite(axis)) and np.linalg.norm(axis) > 0):
                raise RobotFileError(f"{where}: axis must be finite and non-zero, got {axis}")
            ref = float(model.qpos0[model.jnt_qposadr[j]])
            if not np.isfinite(ref):
                raise RobotFileError(f"{where}: ref must be finite, got {ref}")
            link_name = (
                bodies[b] if k == len(joints) - 1 else f"{bodies[b]}/{_joint_name(model, j)}"
            )
            links.append(Link(link_name, parent, origin @ anchor, axis / np.linalg.norm(axis),
                              q_index[j], prismatic=kind == "slide",
                              offset=-ref,
                              post=None if not np.any(model.jnt_pos[j]) else back))  # fmt: skip
            parent, origin = len(links) - 1, np.eye(4)
        if not joints:
            links.append(Link(bodies[b], parent, origin, np.array([1.0, 0, 0]), -1))
        body_link[b] = len(links) - 1
    return links, body_link, q_joints


def _body_joints(model, b: int) -> list[int]:
    start = int(model.body_jntadr[b])
    return list(range(start, start + int(model.body_jntnum[b]))) if start >= 0 else []


def _joint_name(model, j: int) -> str:
    return _name(model.joint(j).name, f"joint{j}")


def _joint_row(path, model, j: int) -> list:
    """[name, type, lower, upper] of a hinge or slide joint (a limited hinge is
    revolute, an unlimited one continuous); SI units, as MuJoCo compiled them."""
    kind = _JOINT_TYPES[model.jnt_type[j]]
    name = _joint_name(model, j)
    if not model.jnt_limited[j]:
        if kind == "slide":
            raise RobotFileError(
                f"{path}: joint {name!r}: a slide joint needs a range to be checked"
            )
        return [name, "continuous", -np.inf, np.inf]
    lo, hi = (float(x) for x in model.jnt_range[j])
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise RobotFileError(f"{path}: joint {name!r}: range must be finite, lower <= upper")
    return [name, "prismatic" if kind == "slide" else "revolute", lo, hi]


def _pose(path, model, bodies, b: int) -> np.ndarray:
    """(4, 4) frame of body b in its parent's, as compiled."""
    return _transform(model.body_pos[b], model.body_quat[b], f"{path}: body {bodies[b]!r}")


def _transform(pos, quat, where: str) -> np.ndarray:
    """(4, 4) of a position (metres, within `hull.MAX_LENGTH_M`) and a MuJoCo
    quaternion (w, x, y, z; finite, non-zero).

    Raises:
      RobotFileError: a value that is not finite or out of range, naming `where`."""
    quat = np.asarray(quat, float)
    norm = float(np.linalg.norm(quat))
    try:
        pos = hull.check_lengths(pos, f"{where}: pos")
    except ValueError as err:
        raise RobotFileError(str(err)) from None
    if not (np.isfinite(norm) and norm > 0):
        raise RobotFileError(f"{where}: orientation must be finite and non-zero, got {quat}")
    w, x, y, z = quat / norm
    out = np.eye(4)
    out[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    out[:3, 3] = pos
    return out


def _colliders(path, model, bodies, geoms, group, body_link, shapes):
    """(colliders, {geom: [(arm, collider name), ...]}) of the checked geoms, numbered
    per arm."""
    per_arm: dict[str, int] = {}
    out, pieces = [], {}
    for g in geoms:
        b = int(model.geom_bodyid[g])
        name = _name(model.geom(g).name, f"{bodies[b]}/geom{g - int(model.body_geomadr[b])}")
        where = f"{path}: geom {name!r} of body {bodies[b]!r}"
        frame = _transform(model.geom_pos[g], model.geom_quat[g], where)
        shells = _geom_points(model, g, where, shapes)
        names = [name if len(shells) == 1 else f"{name}#{i}" for i in range(len(shells))]
        arm = group[bodies[b]]
        pieces[g] = [(arm, n) for n in names]
        for piece, (local, added) in zip(names, shells, strict=True):
            points = local @ frame[:3, :3].T + frame[:3, 3]
            out.append(Collider(arm, per_arm.setdefault(arm, 0), piece, points, body_link[b],
                                float(added)))  # fmt: skip
            per_arm[arm] += 1
    seen = [c.name for c in out]
    if len(set(seen)) != len(seen):
        twice = sorted({n for n in seen if seen.count(n) > 1})
        raise RobotFileError(f"{path}: geom name(s) {twice[:3]} are used twice")
    return out, pieces


def _geom_points(model, g: int, where: str, shapes: Shapes) -> list:
    """[((n, 3) vertices, added metres), ...] of geom g in its own frame."""
    kind = GEOM_TYPES[model.geom_type[g]]
    size = np.asarray(model.geom_size[g], float)
    try:
        if kind != "mesh":
            hull.check_lengths(size, "size")
        if kind == "box":
            return [shape_collider("box", 2 * size, max_vertices=shapes.max_vertices)]
        if kind == "sphere":
            return [shape_collider("sphere", size[0], max_vertices=shapes.max_vertices)]
        if kind in ("capsule", "cylinder"):
            return [shape_collider(kind, (size[0], 2 * size[1]),
                                   max_vertices=shapes.max_vertices)]  # fmt: skip
        if kind == "ellipsoid":
            unit = hull.sphere_points(1.0, max_vertices=shapes.max_vertices)
            far = float(np.linalg.norm(unit, axis=1).max()) - 1.0
            points = unit * hull.check_lengths(size, "ellipsoid radii")
            hull.check_solid(points)
            return [(points, far * float(size.max()))]
        if kind == "mesh":
            mesh = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            vertices = np.asarray(model.mesh_vert[v0 : v0 + nv], np.float64)
            faces = np.asarray(model.mesh_face[f0 : f0 + nf], np.int64)
            return mesh_pieces(vertices, faces, shapes)
    except (ValueError, RuntimeError) as err:  # RuntimeError: Qhull on a degenerate mesh
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RobotFileError(f"{where}: {first}") from err
    raise RobotFileError(
        f"{where}: a {kind} geom MuJoCo collides cannot be a convex collider; leave it "
        f"out of the robot's file, or give it contype=0 conaffinity=0"
    )


def _link_content(lk: Link) -> list:
    """A tree link as it enters the robot's fingerprint."""
    post = None if lk.post is None else lk.post.tolist()
    return [lk.name, lk.parent, lk.origin.tolist(), lk.axis.tolist(), lk.joint, lk.prismatic,
            lk.offset, post]  # fmt: skip
