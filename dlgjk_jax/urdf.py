"""Collision geometry of URDF robots as bounded convex colliders.

`urdf_colliders` reads a URDF with yourdfpy and turns every `<collision>` element of
every link into a convex point set in that link's frame: URDF's primitives become the
circumscribed polytopes of `hull.py` (a box exactly, a cylinder as a prism, a sphere as
a tangent-plane polytope), meshes are loaded with trimesh, scaled, and simplified by
`hull.bounded_hull`, which never shrinks a shape. The `<origin>` of the collision
element is applied last (a rigid motion keeps containment). Mesh paths with
`package://PKG/...` are resolved against the directories the caller gives; relative
paths against the URDF's folder. Lengths in metres (URDF's unit).

This is the geometry half of loading URDF robots (kinematic trees are not yet read into
a `Robot`).
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from . import hull
from .robot import RobotFileError


class LinkCollider(NamedTuple):
    """One convex collider of a URDF link."""

    link: str
    """Name of the link it is attached to."""
    name: str
    """The collision element's name, or `"LINK/collision[i]"` when unnamed."""
    points: np.ndarray
    """(n, 3) float64 vertices in the link frame, metres, n <= max_vertices."""


def urdf_colliders(
    path,
    *,
    package_dirs: Mapping[str, str] | Sequence[str] | None = None,
    max_vertices: int = hull.MAX_VERTICES,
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
    model = _read(path)
    out = []
    for link in model.robot.links:
        for i, col in enumerate(link.collisions):
            where = f"{path}: link {link.name!r} collision[{i}]"
            name = col.name or f"{link.name}/collision[{i}]"
            local = _geometry_points(col.geometry, where, path.parent, package_dirs, max_vertices)
            origin = np.eye(4) if col.origin is None else np.asarray(col.origin, np.float64)
            points = local @ origin[:3, :3].T + origin[:3, 3]
            out.append(LinkCollider(link.name, name, points))
    if not out:
        raise RobotFileError(f"{path}: no <collision> elements: nothing to check")
    return out


def _read(path: pathlib.Path):
    """The yourdfpy model of a URDF file, after a strict XML check."""
    import yourdfpy
    from lxml import etree

    if not path.is_file():
        raise RobotFileError(f"{path}: no such URDF file")
    try:  # strict first: yourdfpy recovers from broken XML, and a truncated file
        etree.parse(str(path))  # would silently lose its colliders
    except etree.XMLSyntaxError as err:
        raise RobotFileError(f"{path}: not well-formed XML: {err}") from err
    try:
        return yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as err:  # lxml and yourdfpy raise many kinds
        raise RobotFileError(f"{path}: not a readable URDF: {err}") from err


class ChainJoint(NamedTuple):
    """One joint of a serial chain read from a URDF (URDF's joint model)."""

    name: str
    type: str
    """`"revolute"`, `"continuous"`, `"prismatic"` or `"fixed"`."""
    child: str
    """The link it moves."""
    origin: np.ndarray
    """(4, 4) parent link frame to joint frame at q = 0, metres."""
    axis: np.ndarray
    """(3,) unit axis in the joint frame (rotation or translation)."""
    lower: float
    """Lower limit, radians or metres (-pi for continuous joints, 0 for fixed)."""
    upper: float


def urdf_chain(path, root: str, tip: str) -> list[ChainJoint]:
    """The joints from link `root` down to link `tip` of a URDF, in order.

    The child link of joint i has the frame `T_{i-1} @ origin_i @ motion(axis_i, q_i)`
    (URDF's joint model), with `T_{-1}` the root link's frame: `kinematics.chain_frames`
    of `chain_arrays(chain)`.

    Raises:
      RobotFileError: unknown links, `tip` not below `root`, or a joint type other
        than revolute, continuous, prismatic and fixed, or a mimic joint.
    """
    path = pathlib.Path(path)
    model = _read(path)
    links = {link.name for link in model.robot.links}
    for name in (root, tip):
        if name not in links:
            raise RobotFileError(f"{path}: no link {name!r}")
    by_child = {j.child: j for j in model.robot.joints}
    chain, link = [], tip
    while link != root:
        if link not in by_child:
            raise RobotFileError(f"{path}: link {tip!r} is not below link {root!r}")
        joint = by_child[link]
        where = f"{path}: joint {joint.name!r}"
        if joint.type not in ("revolute", "continuous", "prismatic", "fixed"):
            raise RobotFileError(f"{where}: joint type {joint.type!r} is not supported")
        if joint.mimic is not None:
            raise RobotFileError(f"{where}: mimic joints are not supported")
        axis = np.array([1.0, 0, 0])  # URDF's default; a fixed joint's axis is unused
        if joint.type != "fixed" and joint.axis is not None:
            axis = np.asarray(joint.axis, float)
            if not np.linalg.norm(axis) > 0:
                raise RobotFileError(f"{where}: axis must be non-zero")
        if joint.type == "continuous":
            lower, upper = -np.pi, np.pi
        elif joint.type == "fixed":
            lower = upper = 0.0
        else:
            if joint.limit is None or joint.limit.lower is None or joint.limit.upper is None:
                raise RobotFileError(f"{where}: a {joint.type} joint needs <limit lower upper>")
            lower, upper = float(joint.limit.lower), float(joint.limit.upper)
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
        chain.append(
            ChainJoint(
                joint.name,
                joint.type,
                joint.child,
                origin,
                axis / np.linalg.norm(axis),
                lower,
                upper,
            )
        )
        link = joint.parent
    return chain[::-1]


def chain_arrays(chain: list[ChainJoint]):
    """The arrays `kinematics.chain_frames` takes, for a chain from `urdf_chain`:
    (n, 4, 4) origins, (n, 3) unit axes and (n,) is_prismatic (fixed joints take q = 0)."""
    origins = np.stack([j.origin for j in chain])
    axes = np.stack([j.axis for j in chain])
    return origins, axes, np.array([j.type == "prismatic" for j in chain])


def _geometry_points(geometry, where, folder, package_dirs, max_vertices) -> np.ndarray:
    """(n, 3) vertices of one URDF `<geometry>` in its own frame."""
    try:
        if geometry.box is not None:
            return hull.box_points(geometry.box.size)
        if geometry.cylinder is not None:
            c = geometry.cylinder
            return hull.cylinder_points(float(c.radius), float(c.length))
        if geometry.sphere is not None:
            return hull.sphere_points(float(geometry.sphere.radius), max_vertices=max_vertices)
        if geometry.mesh is not None:
            file = resolve_mesh(geometry.mesh.filename, folder, package_dirs, where)
            vertices = _mesh_vertices(file, where)
            scale = 1.0 if geometry.mesh.scale is None else geometry.mesh.scale
            return hull.bounded_hull(vertices * np.asarray(scale), max_vertices=max_vertices)
    except ValueError as err:
        raise RobotFileError(f"{where}: {err}") from err
    raise RobotFileError(f"{where}: no box, cylinder, sphere or mesh geometry")


def resolve_mesh(filename: str, folder, package_dirs, where: str = "") -> pathlib.Path:
    """The file a URDF mesh reference names (`package://`, `file://` or a relative path).

    Raises:
      RobotFileError: no such file; the message lists the places tried.
    """
    tried = []
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        if isinstance(package_dirs, Mapping):
            if package in package_dirs:
                tried.append(pathlib.Path(package_dirs[package]) / rest)
        else:
            tried += [pathlib.Path(d) / package / rest for d in package_dirs or ()]
        if not tried:
            raise RobotFileError(
                f"{where}: mesh {filename!r} is in package {package!r}: "
                "give its folder in package_dirs"
            )
    elif filename.startswith("file://"):
        tried.append(pathlib.Path(filename[len("file://") :]))
    else:
        tried.append(pathlib.Path(folder) / filename)
    for candidate in tried:
        if candidate.is_file():
            return candidate
    raise RobotFileError(
        f"{where}: mesh {filename!r} not found (tried {', '.join(map(str, tried))})"
    )


def _mesh_vertices(file: pathlib.Path, where: str) -> np.ndarray:
    """(n, 3) vertices of a mesh file (any format trimesh reads: STL, OBJ, DAE, ...)."""
    import trimesh

    try:
        mesh = trimesh.load(str(file), force="mesh")
    except Exception as err:  # trimesh raises many kinds
        raise RobotFileError(f"{where}: cannot read mesh {file}: {err}") from err
    vertices = np.asarray(getattr(mesh, "vertices", ()), np.float64).reshape(-1, 3)
    if len(vertices) < 4:
        raise RobotFileError(f"{where}: mesh {file} has {len(vertices)} vertices (< 4)")
    return vertices
