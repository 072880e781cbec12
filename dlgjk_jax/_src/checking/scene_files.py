"""Scene files: obstacles and attached objects from YAML or JSON, or MoveIt's `.scene`.

YAML / JSON (`read_scene`; lengths in metres, angles in radians):

    base_pose: {xyz: [0, 0, 0], rpy: [0, 0, 0]}   # the robot's base in the world
    objects:
      - name: table
        box: [1.2, 0.8, 0.05]                       # edge lengths
        pose: {xyz: [0.7, 0, 0.4], rpy: [0, 0, 0]}   # or quat: [x, y, z, w]
        frame: world                                 # or base (default world)
      - {name: post, cylinder: [0.05, 1.0], pose: {xyz: [0.5, 0.5, 0.5]}}  # radius, length
      - {name: ball, sphere: 0.1}
      - {name: rail, capsule: [0.03, 0.6]}           # radius, cylinder length
      - {name: bin, mesh: bin.stl, scale: [1, 1, 1]}  # relative to this file
    attached:
      - {name: part, box: [0.05, 0.05, 0.1], link: l_gripper_l_finger,
         pose: {xyz: [0, 0, 0.05]}, touch_links: [l_gripper_r_finger]}

Each object has one shape (`box`, `sphere`, `cylinder`, `capsule`, `cone`, `mesh`,
`points`). MoveIt's text format (`.scene`: objects with a pose and shapes, each with
a pose and a colour; box, sphere, cylinder, cone and mesh shapes) is read as MoveIt
writes it, in the world frame; several shapes of one object become obstacles named
`OBJECT/0`, `OBJECT/1`, ...

Every refusal is one `ValueError` (`RobotFileError`) naming the file and the field:
unknown keys (with the nearest valid one), duplicate keys, sizes that are not positive
finite lengths, a missing mesh, a plane (unbounded: no convex hull holds it).
"""

from __future__ import annotations

import pathlib

import numpy as np

from ..files import unknown_key_hint
from ..geometry import hull
from ..robots import scene as sc
from ..robots.types import RobotFileError
from ..robots.urdf_geometry import GEOMETRIES, TOLERANCE_M, Shapes, mesh_pieces, mesh_triangles
from .documents import parse_document, read_text

SHAPE_KEYS = ("box", "sphere", "cylinder", "capsule", "cone", "mesh", "points")
KEYS = {
    "scene": ("base_pose", "objects", "attached"),
    "object": ("name", "pose", "frame", "scale", "geometry", "tolerance_mm") + SHAPE_KEYS,
    "attached": ("name", "pose", "link", "touch_links", "scale") + SHAPE_KEYS,
    "pose": ("xyz", "rpy", "quat"),
}
MAX_OBJECTS = 10_000
"""The most objects a scene file may hold."""
MESH_GEOMETRY = "auto"
"""How a mesh obstacle becomes colliders unless its `geometry` says (`urdf_geometry.
Shapes`): decomposed into convex pieces where its single hull adds more than
`tolerance_mm` (default `TOLERANCE_M`), so that a bin or a fixture keeps its opening."""


def read_scene(path) -> sc.Scene:
    """A `Scene` from a `.yaml`, `.yml`, `.json` or MoveIt `.scene` file.

    Raises:
      RobotFileError: the file is missing, malformed or holds a bad field (named).
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise RobotFileError(f"{path}: no such scene file")
    try:
        text = read_text(path, "scene")
        if path.suffix.lower() == ".scene":
            return _moveit_scene(path, text)
        kind = "json" if path.suffix.lower() == ".json" else "yaml"
        return _document_scene(path, parse_document(path, text, kind))
    except RobotFileError:
        raise
    except ValueError as err:
        message = str(err) if str(err).startswith(str(path)) else f"{path}: {err}"
        raise RobotFileError(message) from None


def _document_scene(path: pathlib.Path, doc) -> sc.Scene:
    if not isinstance(doc, dict):
        raise RobotFileError(f"{path}: a scene is a mapping with objects and attached")
    _known(path, doc, "scene", "")
    base = _pose(path, doc.get("base_pose"), "base_pose")
    objects = _items(path, doc, "objects")
    attached = _items(path, doc, "attached")
    obstacles = tuple(o for k, item in enumerate(objects) for o in _obstacles(path, item, k))
    carried = tuple(_attached(path, item, f"attached[{k}]") for k, item in enumerate(attached))
    return sc.Scene(obstacles, carried, base, str(path))


def _obstacles(path, item: dict, k: int) -> list[sc.Obstacle]:
    """The obstacles of `objects[k]`: one, or one per convex piece of a decomposed mesh,
    named NAME#0, NAME#1, ..."""
    where = f"objects[{k}]"
    name = _name(path, item, where)
    pieces = _shape(path, item, where, _mesh_shapes(path, item, where))
    pose = _pose(path, item.get("pose"), f"{where}.pose")
    frame = _string(path, item.get("frame", "world"), f"{where}.frame")
    return [
        sc.Obstacle(name if len(pieces) == 1 else f"{name}#{j}", points, pose, frame, added)
        for j, (points, added) in enumerate(pieces)
    ]


def _mesh_shapes(path, item: dict, where: str) -> Shapes:
    """How the object's mesh becomes colliders (`geometry`, `tolerance_mm`)."""
    if "mesh" not in item:
        for key in ("geometry", "tolerance_mm"):
            if key in item:
                raise RobotFileError(f"{path}: {where}.{key}: only a mesh takes {key}")
    geometry = item.get("geometry", MESH_GEOMETRY)
    if geometry not in GEOMETRIES:
        raise RobotFileError(
            f"{path}: {where}.geometry must be one of {', '.join(GEOMETRIES)}, got {geometry!r}"
        )
    tolerance = item.get("tolerance_mm", TOLERANCE_M * 1e3)
    if (
        isinstance(tolerance, bool)
        or not isinstance(tolerance, int | float)
        or not (np.isfinite(tolerance) and tolerance >= 0)
    ):
        raise RobotFileError(f"{path}: {where}.tolerance_mm must be a number >= 0 (millimetres)")
    return Shapes(geometry=geometry, tolerance=float(tolerance) * 1e-3)


def _attached(path, item: dict, where: str) -> sc.Attached:
    touch = item.get("touch_links", [])
    if not isinstance(touch, list) or not all(isinstance(t, str) for t in touch):
        raise RobotFileError(f"{path}: {where}.touch_links must be a list of link names")
    if "link" not in item:
        raise RobotFileError(f"{path}: {where}: needs link (the link that carries it)")
    ((points, added),) = _shape(path, item, where, Shapes(geometry="hull"))
    return sc.Attached(
        _name(path, item, where),
        points,
        _string(path, item["link"], f"{where}.link"),
        _pose(path, item.get("pose"), f"{where}.pose"),
        tuple(touch),
        added,
    )


def _items(path, doc: dict, key: str) -> list[dict]:
    items = doc.get(key, [])
    if not isinstance(items, list) or len(items) > MAX_OBJECTS:
        raise RobotFileError(f"{path}: {key} must be a list of at most {MAX_OBJECTS:,} objects")
    kind = "object" if key == "objects" else "attached"
    for k, item in enumerate(items):
        if not isinstance(item, dict):
            raise RobotFileError(f"{path}: {key}[{k}] must be a mapping")
        _known(path, item, kind, f"{key}[{k}]")
    return items


def _known(path, table: dict, kind: str, where: str) -> None:
    for key in table:
        if key not in KEYS[kind]:
            field = f"{where}.{key}" if where else str(key)
            raise RobotFileError(
                f"{path}: {field}: unknown key (valid here: {', '.join(KEYS[kind])})"
                + unknown_key_hint(key, KEYS[kind])
            )


def _name(path, item: dict, where: str) -> str:
    name = item.get("name")
    if not isinstance(name, str) or not name or "/" in name:
        raise RobotFileError(f"{path}: {where}.name must be a non-empty name without '/'")
    return name


def _string(path, value, where: str) -> str:
    if not isinstance(value, str):
        raise RobotFileError(f"{path}: {where} must be a string, got {value!r}")
    return value


def _shape(path: pathlib.Path, item: dict, where: str, shapes: Shapes) -> list:
    """The object's one shape as [(containing points, added metres), ...]
    (`scene.shape_collider`; a mesh as `shapes` asks, `urdf_geometry.mesh_pieces`)."""
    given = [k for k in SHAPE_KEYS if k in item]
    if len(given) != 1:
        raise RobotFileError(
            f"{path}: {where}: give exactly one shape of {', '.join(SHAPE_KEYS)}, got "
            f"{given or 'none'}"
        )
    (kind,) = given
    try:
        if kind == "mesh":
            file = path.parent / _string(path, item["mesh"], f"{where}.mesh")
            if not file.is_file():
                raise RobotFileError(f"{path}: {where}.mesh: no such file {file}")
            scale = hull.check_lengths(item.get("scale", [1, 1, 1]), "scale").reshape(3)
            vertices, faces = mesh_triangles(file, f"{path}: {where}.mesh")
            return mesh_pieces(vertices * scale, faces, shapes)
        if "scale" in item:
            raise RobotFileError(f"{path}: {where}.scale: only a mesh takes a scale")
        return [sc.shape_collider(kind, _numbers(item[kind]))]
    except ValueError as err:
        if isinstance(err, RobotFileError) and str(err).startswith(str(path)):
            raise
        raise RobotFileError(f"{path}: {where}.{kind}: {err}") from None


def _numbers(value) -> np.ndarray:
    """Numbers of a size field (booleans and strings are not lengths)."""
    arr = np.asarray(value, dtype=object)
    flat = arr.reshape(-1)
    if flat.size == 0 or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in flat
    ):
        raise ValueError(f"must be a number or a list of numbers, got {value!r}")
    return arr.astype(np.float64)


def _pose(path, value, where: str) -> np.ndarray:
    if value is None:
        return np.eye(4)
    if not isinstance(value, dict):
        raise RobotFileError(f"{path}: {where} must be a mapping of xyz and rpy or quat")
    _known(path, value, "pose", where)
    try:
        return sc.pose_matrix(
            _numbers(value.get("xyz", [0, 0, 0])),
            None if "rpy" not in value else _numbers(value["rpy"]),
            None if "quat" not in value else _numbers(value["quat"]),
        )
    except ValueError as err:
        raise RobotFileError(f"{path}: {where}: {err}") from None


def _moveit_scene(path: pathlib.Path, text: str) -> sc.Scene:
    """MoveIt's text format: the scene name, then per object `* NAME`, its pose (the
    newer format), its shape count, each shape (kind, sizes, pose, colour), its
    subframes (newer format), and `.` at the end."""
    reader = _Tokens(path, text)
    new_format = reader.new_format()
    obstacles = []
    while True:
        marker = reader.word("an object marker '*' or the end '.'")
        if marker == ".":
            return sc.Scene(tuple(obstacles), (), np.eye(4), str(path))
        if marker != "*":
            raise RobotFileError(f"{path}: line {reader.line}: expected '*' or '.', got {marker!r}")
        name = reader.rest_of_line("an object name")
        pose = reader.pose() if new_format else np.eye(4)
        shapes = int(reader.number("the shape count"))
        if not 0 <= shapes <= MAX_OBJECTS:
            raise RobotFileError(f"{path}: object {name!r}: {shapes} shapes")
        for k in range(shapes):
            pieces = reader.shape(name)
            shape_pose = reader.pose()
            for _ in range(4):
                reader.number("a colour value")
            label = name if shapes == 1 else f"{name}/{k}"
            for j, (points, added) in enumerate(pieces):
                piece = label if len(pieces) == 1 else f"{label}#{j}"
                obstacles.append(sc.Obstacle(piece, points, pose @ shape_pose, "world", added))
        if new_format:
            for _ in range(int(reader.number("the subframe count"))):
                reader.word("a subframe name")
                reader.pose()


class _Tokens:
    """Whitespace-separated tokens of a `.scene` text, with line numbers for errors."""

    def __init__(self, path: pathlib.Path, text: str):
        self.path, self.lines = path, text.splitlines()
        self.row, self.tokens, self.line = 1, [], 1  # row 0 is the scene name

    def new_format(self) -> bool:
        """MoveIt's rule: the line after the first `*` holds spaces in the newer
        format (an object pose) and one number in the older (a shape count)."""
        for i, line in enumerate(self.lines):
            if line.lstrip().startswith("*"):
                following = self.lines[i + 1].strip() if i + 1 < len(self.lines) else ""
                return " " in following
        return False

    def _fill(self, what: str) -> None:
        while not self.tokens:
            if self.row >= len(self.lines):
                raise RobotFileError(f"{self.path}: ends before {what} (no '.' at the end?)")
            self.tokens, self.line = self.lines[self.row].split(), self.row + 1
            self.row += 1

    def word(self, what: str) -> str:
        self._fill(what)
        return self.tokens.pop(0)

    def rest_of_line(self, what: str) -> str:
        rest = " ".join(self.tokens).strip()
        self.tokens = []
        if not rest:
            raise RobotFileError(f"{self.path}: line {self.line}: expected {what}")
        return rest

    def number(self, what: str) -> float:
        token = self.word(what)
        try:
            value = float(token)
        except ValueError:
            raise RobotFileError(
                f"{self.path}: line {self.line}: expected {what}, got {token!r}"
            ) from None
        if not np.isfinite(value):
            raise RobotFileError(f"{self.path}: line {self.line}: {what} must be finite")
        return value

    def pose(self) -> np.ndarray:
        xyz = [self.number("a position") for _ in range(3)]
        quat = [self.number("an orientation (quaternion)") for _ in range(4)]
        try:
            return sc.pose_matrix(xyz, quat=quat)
        except ValueError as err:
            raise RobotFileError(f"{self.path}: line {self.line}: {err}") from None

    def shape(self, name: str) -> list:
        """[(points, added metres), ...] of the next shape (a mesh as `MESH_GEOMETRY`)."""
        kind = self.word("a shape")
        sizes = {"box": 3, "sphere": 1, "cylinder": 2, "cone": 2}
        try:
            if kind in sizes:
                size = [self.number(f"a {kind} size") for _ in range(sizes[kind])]
                return [sc.shape_collider(kind, size[0] if kind == "sphere" else size)]
            if kind == "mesh":
                n_vertices = int(self.number("the mesh's vertex count"))
                n_triangles = int(self.number("the mesh's triangle count"))
                if not (4 <= n_vertices <= 10_000_000 and 0 <= n_triangles <= 20_000_000):
                    raise ValueError(f"{n_vertices} vertices and {n_triangles} triangles")
                vertices = [self.number("a mesh vertex") for _ in range(3 * n_vertices)]
                corners = [self.number("a mesh triangle") for _ in range(3 * n_triangles)]
                faces = np.reshape(np.asarray(corners, np.int64), (-1, 3))
                if (
                    not np.array_equal(faces.reshape(-1), corners)
                    or faces.size
                    and not (0 <= faces.min() and faces.max() < n_vertices)
                ):
                    raise ValueError("a triangle names a vertex the mesh does not have")
                points = np.reshape(vertices, (-1, 3))
                hull.check_solid(points)
                return mesh_pieces(points, faces, Shapes(geometry=MESH_GEOMETRY))
        except ValueError as err:
            if isinstance(err, RobotFileError):
                raise
            raise RobotFileError(
                f"{self.path}: line {self.line}: object {name!r}: {kind}: {err}"
            ) from None
        if kind == "plane":
            raise RobotFileError(
                f"{self.path}: line {self.line}: object {name!r}: a plane is unbounded; give "
                f"a thin box instead"
            )
        raise RobotFileError(
            f"{self.path}: line {self.line}: object {name!r}: unknown shape {kind!r}"
        )
