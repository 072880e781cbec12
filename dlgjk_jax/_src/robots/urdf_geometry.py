"""URDF `<geometry>` elements as point sets, and the mesh files they name.

`geometry_points` turns one element into the vertices of bounded convex colliders
(`geometry/hull.py`: a box exactly, a cylinder as a prism, a sphere as a containing
polytope, a mesh as one containing hull or, where `Shapes` asks, as convex pieces whose
union contains it, `geometry/decompose.py`; nothing ever shrinks a shape), in the
element's own frame, metres. `resolve_mesh` finds the file a mesh reference names
(`package://`, `package:///`, `file://`, relative), `package_folders` reads the forms
a caller may give the package folders in.
"""

from __future__ import annotations

import collections
import hashlib
import os
import pathlib
import threading
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from ..geometry import hull, piece_cache
from .robot_data import example_robot_share
from .types import RobotFileError


class Shapes(NamedTuple):
    """How URDF elements become colliders."""

    max_vertices: int = hull.MAX_VERTICES
    """Vertex bound of each collider (`hull.containing_hull`)."""
    geometry: str = "hull"
    """`"hull"`: one containing hull per element; `"decomposed"`: meshes as the convex
    pieces that add least (`decompose.decompose`, tolerance 0); `"auto"`: a mesh is
    decomposed where its single hull adds more than `tolerance`."""
    tolerance: float = 0.002
    """Metres, for `"auto"` (`TOLERANCE_M`)."""

    def check(self) -> Shapes:
        if self.geometry not in GEOMETRIES:
            raise ValueError(f"geometry must be one of {', '.join(GEOMETRIES)}, got "
                             f"{self.geometry!r}")  # fmt: skip
        if not (np.isfinite(self.tolerance) and self.tolerance >= 0):
            raise ValueError(f"geometry_tolerance must be >= 0 metres, got {self.tolerance!r}")
        return self


GEOMETRIES = ("hull", "decomposed", "auto")
TOLERANCE_M = Shapes._field_defaults["tolerance"]
"""What a mesh's single hull may add before `"auto"` decomposes it, metres."""


def geometry_points(geometry, where, folder, package_dirs, shapes: Shapes) -> list:
    """[((n, 3) vertices, added metres), ...] of one URDF `<geometry>` in its own frame:
    solids (`hull.check_solid`: at least 4 points, not flat) whose union contains the
    element (one, unless a mesh is decomposed), and the largest distance of a point of
    each from the element (a box adds 0; a cylinder its prism's `radius (1 / cos(pi /
    sides) - 1)`; a sphere its polytope's farthest vertex; a mesh's hull
    `hull.containing_hull`'s distance from the mesh's hull, a piece its measured
    concavity, `decompose.concavity`)."""
    try:
        out = _points(geometry, where, folder, package_dirs, shapes)
        if geometry.mesh is None:  # a mesh's pieces are checked by `mesh_pieces`
            for points, _ in out:
                hull.check_solid(points)
        return out
    except RobotFileError:  # already names the file and the link
        raise
    except (ValueError, RuntimeError) as err:  # RuntimeError: Qhull on a degenerate mesh
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RobotFileError(f"{where}: {first}") from err


def _points(geometry, where, folder, package_dirs, shapes: Shapes) -> list:
    max_vertices = shapes.max_vertices
    if geometry.box is not None:
        return [(hull.box_points(geometry.box.size), 0.0)]
    if geometry.cylinder is not None:
        radius, sides = float(geometry.cylinder.radius), hull.cylinder_sides(max_vertices)
        points = hull.cylinder_points(radius, float(geometry.cylinder.length), sides=sides)
        return [(points, radius * (1 / np.cos(np.pi / sides) - 1))]
    if geometry.sphere is not None:
        radius = float(geometry.sphere.radius)
        points = hull.sphere_points(radius, max_vertices=max_vertices)
        return [(points, float(np.linalg.norm(points, axis=1).max() - radius))]
    if geometry.mesh is not None:
        if not geometry.mesh.filename:
            raise RobotFileError(f"{where}: <mesh> needs a filename attribute")
        file = resolve_mesh(geometry.mesh.filename, folder, package_dirs, where)
        vertices, faces = mesh_triangles(file, where)
        scale = 1.0 if geometry.mesh.scale is None else geometry.mesh.scale
        return mesh_pieces(vertices * hull.check_lengths(scale, "mesh scale"), faces, shapes)
    raise RobotFileError(f"{where}: no box, cylinder, sphere or mesh geometry")


def mesh_pieces(vertices: np.ndarray, faces: np.ndarray, shapes: Shapes) -> list:
    """[((n, 3) vertices, added metres), ...] of a mesh ((v, 3) vertices, metres, (f, 3)
    triangles), as `shapes` asks: one containing hull (`hull.containing_hull`; always
    for a point cloud, f = 0), or convex pieces whose union contains its solid
    (`decompose.decomposition`, kept on disk by `piece_cache`), each a solid
    (`hull.check_solid`). The one rule for robot links and scene meshes.

    Raises:
      ValueError: the mesh is not finite, too large, too few points or flat."""
    if shapes.geometry == "hull" or len(faces) == 0:
        out = [remembered_hull(vertices, shapes.max_vertices)]
    else:
        tolerance = 0.0 if shapes.geometry == "decomposed" else shapes.tolerance
        found = piece_cache.cached_decomposition(vertices, faces, tolerance=tolerance,
                                                 max_vertices=shapes.max_vertices)  # fmt: skip
        out = [(p.points, p.added_m) for p in found.pieces]
    for points, _ in out:
        hull.check_solid(points)
    return out


HULLS_REMEMBERED = 4096
"""Containing hulls `remembered_hull` keeps in memory (about 1.5 KB each)."""
_hulls: collections.OrderedDict = collections.OrderedDict()
_hulls_lock = threading.Lock()


def remembered_hull(vertices: np.ndarray, max_vertices: int) -> tuple[np.ndarray, float]:
    """`hull.containing_hull(vertices, max_vertices=max_vertices)`, computed once per
    process for the same (n, 3) vertices (metres, keyed by their SHA-256) and bound: a
    robot loaded again (each `dlgjk` command in one process, a notebook's second
    `load_robot`) reuses its hulls instead of computing them again (a second each for
    Talos's 47 meshes). The least recently used are dropped beyond `HULLS_REMEMBERED`;
    each caller gets its own copy of the vertices."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    key = (hashlib.sha256(v.tobytes()).digest(), v.shape, int(max_vertices))
    with _hulls_lock:
        found = _hulls.get(key)
        if found is not None:
            _hulls.move_to_end(key)
    if found is None:
        found = hull.containing_hull(v, max_vertices=max_vertices)
        with _hulls_lock:
            _hulls[key] = found
            while len(_hulls) > HULLS_REMEMBERED:
                _hulls.popitem(last=False)
    return found[0].copy(), found[1]


def package_folders(package_dirs) -> Mapping[str, pathlib.Path] | list[pathlib.Path]:
    """`package_dirs` in one form: a `{package: folder}` mapping, or a list of folders
    that contain packages, from a str, a path, a sequence of them or None (no folders).
    The installed `example-robot-data` share folder is always searched last."""
    if isinstance(package_dirs, Mapping):
        return {str(k): pathlib.Path(v) for k, v in package_dirs.items()}
    if package_dirs is None:
        return []
    if isinstance(package_dirs, str | os.PathLike):
        return [pathlib.Path(package_dirs)]
    return [pathlib.Path(d) for d in package_dirs]


def resolve_mesh(filename: str, folder, package_dirs, where: str = "") -> pathlib.Path:
    """The file a URDF mesh reference names.

    `package://PKG/rest` and `package:///PKG/rest` (as ROS and Pinocchio read them:
    the first path element is the package) are looked up in `package_dirs` (see
    `package_folders`); a package found in none of them, in the installed
    example-robot-data; `file://` paths and
    absolute paths as given; other paths relative to the URDF's `folder`.

    Raises:
      RobotFileError: no such file; the message lists the places tried.
    """
    tried = []
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].lstrip("/").partition("/")
        dirs = package_folders(package_dirs)
        if isinstance(dirs, Mapping):
            tried += [dirs[package] / rest] if package in dirs else []
        else:
            tried += [d / package / rest for d in dirs]
        depth = len(pathlib.PurePosixPath(rest).parts)  # c.parents[depth - 1]: the package
        given = any(c.parents[depth - 1].is_dir() for c in tried)
        share = _installed_share()
        if not given and share is not None:  # only for packages the caller did not give
            tried.append(share / package / rest)
    elif filename.startswith("file://"):
        tried.append(pathlib.Path(filename[len("file://") :]))
    else:
        tried.append(pathlib.Path(folder) / filename)
    for candidate in tried:
        if candidate.is_file():
            return candidate
    hint = ""
    if filename.startswith("package://"):
        hint = (
            f"; give the folder that holds {package}/ in package_dirs (--package-dir), "
            f"or {{{package!r}: its folder}}"
        )
    raise RobotFileError(
        f"{where}: mesh {filename!r} not found (tried {', '.join(map(str, tried))}){hint}"
    )


def _installed_share() -> pathlib.Path | None:
    """The installed example-robot-data share folder, or None."""
    try:
        return example_robot_share()
    except ImportError:
        return None


def mesh_vertices(file: pathlib.Path, where: str) -> np.ndarray:
    """(n, 3) vertices of a mesh file: `mesh_triangles`' vertices."""
    return mesh_triangles(file, where)[0]


def mesh_triangles(file: pathlib.Path, where: str) -> tuple[np.ndarray, np.ndarray]:
    """((n, 3) vertices, (f, 3) triangles into them) of a mesh file (any format trimesh
    reads: STL, OBJ, DAE, ...): the vertices its faces use (all of them for a point
    cloud, then f = 0), as written in the file.

    Read unprocessed, so that a NaN or infinite vertex is an error rather than
    silently dropped (trimesh's processing removes it, shrinking the shape)."""
    import trimesh

    try:
        mesh = trimesh.load(str(file), force="mesh", process=False)
    except Exception as err:  # trimesh raises many kinds
        raise RobotFileError(f"{where}: cannot read mesh {file}: {err}") from err
    vertices = np.asarray(getattr(mesh, "vertices", ()), np.float64).reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", ()), np.int64).reshape(-1)
    if not np.all(np.isfinite(vertices)):
        bad = int(np.flatnonzero(~np.isfinite(vertices).all(1))[0])
        raise RobotFileError(f"{where}: mesh {file}: vertex {bad} is not finite: {vertices[bad]}")
    if faces.size:
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise RobotFileError(f"{where}: mesh {file}: a face names a vertex it does not have")
        used = np.zeros(len(vertices), bool)
        used[faces] = True
        renumber = np.cumsum(used) - 1
        vertices, faces = vertices[used], renumber[faces]
    if len(vertices) < 4:
        raise RobotFileError(f"{where}: mesh {file} has {len(vertices)} vertices (< 4)")
    return vertices, faces.reshape(-1, 3)
