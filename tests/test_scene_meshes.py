"""Mesh obstacles in convex pieces: a U-shaped bin read from a scene file becomes pieces
whose union contains its solid (judged by the closed form of the solid), so a hand in
its opening is free (judged by coal on the original sphere and the mesh), where one
hull of the bin calls it a collision. Read from YAML and from MoveIt's `.scene`;
hostile `geometry` fields are one-line errors."""

import re

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import RobotFileError
from dlgjk_jax._src.checking.colliders import collider_poses
from dlgjk_jax._src.checking.scene_files import read_scene

from .helpers import U_SLOT_Z, covered, in_u, u_block
from .robot_files import ARMS, TWO_ARMS

coal = pytest.importorskip("coal", reason="coal is in the 'test' extra")
pytest.importorskip("trimesh")

HAND_IN_SLOT = np.array([0.0, 0.0, 0.035])  # in the bin's frame: 15 mm above the slot floor


def _bin_scene(tmp_path, geometry: str | None, at) -> tuple:
    """A YAML scene holding the U block as the mesh obstacle `bin` at `at` (base frame)."""
    solid = u_block()
    solid.export(tmp_path / "u.stl")
    extra = "" if geometry is None else f", geometry: {geometry}"
    path = tmp_path / f"bin_{geometry}.yaml"
    path.write_text(
        f"objects:\n  - {{name: bin, mesh: u.stl{extra}, frame: base, "
        f"pose: {{xyz: {list(map(float, at))}}}}}\n"
    )
    return path, solid


def test_a_mesh_obstacle_becomes_pieces_that_contain_its_solid(tmp_path):
    path, solid = _bin_scene(tmp_path, None, (0, 0, 0))  # the default: auto
    pieces = read_scene(path).obstacles
    assert len(pieces) > 1 and all(o.name.startswith("bin#") for o in pieces)
    rng = np.random.default_rng(4)
    p = rng.uniform(-0.16, 0.16, (40_000, 3))
    assert covered([o.points for o in pieces], p[in_u(p)]).all()
    assert covered([o.points for o in pieces], solid.vertices).all()
    (one,) = read_scene(_bin_scene(tmp_path, "hull", (0, 0, 0))[0]).obstacles
    assert one.name == "bin"  # its hull holds the slot: 0.15 m deep
    centre = np.array([[0.0, 0.0, U_SLOT_Z]])
    assert covered([one.points], centre).all() and not covered([o.points for o in pieces],
                                                                centre).any()  # fmt: skip


def test_a_hand_in_the_bins_opening_is_free_in_pieces_and_a_collision_in_one_hull(tmp_path):
    """The bin is placed with the hand's centre 15 mm above its slot floor at a free
    state of the twin robot; coal on the original sphere and the bin's mesh (a solid:
    the centre is outside it) gives the true clearance."""
    urdf = tmp_path / "twin.urdf"
    urdf.write_text(re.sub(r"(<limit [^/]*)/>", r'\1 effort="1" velocity="1"/>', TWO_ARMS))
    robot = dlgjk_jax.load_robot(urdf, arms=ARMS)
    q = np.mean(robot.sample_range, 0)
    hand = next(k for k, c in enumerate(robot.colliders) if c.name.startswith("l_hand"))
    _, trans = collider_poses(robot, q)
    at = np.asarray(trans)[hand] - HAND_IN_SLOT
    verdicts = {}
    for geometry in ("auto", "hull"):
        path, solid = _bin_scene(tmp_path, geometry, at)
        with_bin = dlgjk_jax.load_robot(urdf, arms=ARMS, scene=path)
        res = dlgjk_jax.exact_check(with_bin, q[None].astype(np.float32), pairs=None)
        verdicts[geometry] = bool(res.pair_collision[0][list(with_bin.pairs).index(_hand_pair(
            with_bin))])  # fmt: skip
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(solid.faces), len(solid.vertices))
    mesh.addVertices(np.asarray(solid.vertices, np.float64))
    mesh.addTriangles(np.asarray(solid.faces, np.int32))
    mesh.endModel()
    clearance = _left_arm_clearance(robot, q, mesh, at)
    assert not in_u(HAND_IN_SLOT[None]).any() and clearance > 0.01
    assert verdicts == {"auto": False, "hull": True}


def _left_arm_clearance(robot, q, mesh, at) -> float:
    """Metres: the smallest coal distance (float64) of the left arm's original URDF
    geometry (Pinocchio's GeometryModel) at `q` from the bin's mesh at `at`."""
    import pinocchio as pin

    from dlgjk_jax.judges import PinocchioReference

    ref = PinocchioReference(robot, geometry="original")
    pin.updateGeometryPlacements(
        ref.model, ref.data, ref.geometry, ref.geometry_data, ref.pin_configuration(q)
    )
    where = coal.Transform3s(np.eye(3), np.asarray(at, np.float64))
    out = np.inf
    for k, obj in enumerate(ref.geometry.geometryObjects):
        frame = ref.model.frames[obj.parentFrame].name
        if not frame.startswith("l_"):
            continue
        pose = ref.geometry_data.oMg[k]
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        placed = coal.Transform3s(pose.rotation, pose.translation)
        out = min(out, coal.distance(obj.geometry, placed, mesh, where, req, res))
    assert np.isfinite(out), "no left-arm geometry judged"
    return float(out)


def _hand_pair(robot) -> tuple[str, str]:
    return next(p for p in robot.pairs if set(p) == {"left", "world"})


def test_a_moveit_scene_mesh_becomes_pieces(tmp_path):
    solid = u_block()
    rows = [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in solid.vertices]
    faces = [" ".join(map(str, f)) for f in solid.faces]
    text = ["cell", "* bin", "1", "mesh", f"{len(rows)} {len(faces)}", *rows, *faces,
            "0 0 0", "0 0 0 1", "0 0 0 0", "."]  # fmt: skip
    path = tmp_path / "bin.scene"
    path.write_text("\n".join(text) + "\n")
    pieces = read_scene(path).obstacles
    assert len(pieces) > 1 and all(o.name.startswith("bin#") for o in pieces)
    assert covered([o.points for o in pieces], solid.vertices).all()
    bad = text[: 5 + len(rows)] + ["0 1 9999"] + text[6 + len(rows) :]
    path.write_text("\n".join(bad) + "\n")
    with pytest.raises(RobotFileError, match="names a vertex") as err:
        read_scene(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


@pytest.mark.parametrize(
    "item, message",
    [
        ("{name: b, box: [1, 1, 1], geometry: hull}", r"objects\[0\].geometry: only a mesh"),
        ("{name: b, sphere: 0.1, tolerance_mm: 1}", r"objects\[0\].tolerance_mm: only a mesh"),
        ("{name: b, mesh: u.stl, geometry: convex}", "geometry must be one of hull"),
        ("{name: b, mesh: u.stl, tolerance_mm: -1}", "tolerance_mm must be a number >= 0"),
        ("{name: b, mesh: u.stl, tolerance_mm: true}", "tolerance_mm must be a number >= 0"),
    ],
)
def test_bad_geometry_fields_are_one_line_errors(tmp_path, item, message):
    u_block().export(tmp_path / "u.stl")
    path = tmp_path / "bad.yaml"
    path.write_text(f"objects:\n  - {item}\n")
    with pytest.raises(RobotFileError, match=message) as err:
        read_scene(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_an_attached_object_takes_no_geometry(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("attached:\n  - {name: p, box: [1, 1, 1], link: l_hand, geometry: hull}\n")
    with pytest.raises(RobotFileError, match=r"attached\[0\].geometry: unknown key"):
        read_scene(path)
