"""Scenes: obstacles and carried objects, read from YAML, JSON and MoveIt's `.scene`,
checked against every link.

The judge is Pinocchio + coal in float64 on Baxter's original geometry, with the
whole-robot pairs of Pinocchio's own joint tree minus the SRDF's, plus the scene's
objects as coal's own primitives (a `coal.Box`, not our hull of it): the table
against every robot element, the carried box against every element but those of the
link that carries it and its touch links (MoveIt's rule), and the two against each
other.
"""

import json

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import RobotFileError
from dlgjk_jax._src.checking.scene_files import read_scene
from dlgjk_jax._src.robots import examples
from dlgjk_jax._src.robots import scene as sc

from .helpers import MOVEIT_SCENE, native_where_built, path_file, run_cli, survey_srdf

TABLE_SIZE, TABLE_XYZ = (0.9, 1.6, 0.05), (0.85, 0.0, -0.18)
BOX_SIZE, BOX_LINK, BOX_XYZ = (0.04, 0.04, 0.06), "left_gripper_base_link", (0.0, 0.0, 0.09)
TOUCH = ("l_gripper_l_finger", "l_gripper_r_finger", "l_gripper_l_finger_tip",
         "l_gripper_r_finger_tip")  # fmt: skip

SCENE_YAML = f"""\
objects:
  - name: table
    box: {list(TABLE_SIZE)}
    pose: {{xyz: {list(TABLE_XYZ)}, rpy: [0, 0, 0.1]}}
attached:
  - name: part
    box: {list(BOX_SIZE)}
    link: {BOX_LINK}
    pose: {{xyz: {list(BOX_XYZ)}}}
    touch_links: [{", ".join(TOUCH)}]
"""


def test_a_yaml_scene_is_the_scene_built_in_python(tmp_path):
    """The file and the Python objects give the same robot (fingerprints equal); JSON
    too; the table is a root of its own and the part hangs under its link."""
    (tmp_path / "s.yaml").write_text(SCENE_YAML)
    built = sc.Scene(
        (sc.Obstacle("table", sc.shape_points("box", TABLE_SIZE),
                     sc.pose_matrix(TABLE_XYZ, rpy=(0, 0, 0.1))),),
        (sc.Attached("part", sc.shape_points("box", BOX_SIZE), BOX_LINK,
                     sc.pose_matrix(BOX_XYZ), TOUCH),),
    )  # fmt: skip
    baxter = dlgjk_jax.load_robot("example:baxter")
    from_file = dlgjk_jax.load_robot("example:baxter", scene=tmp_path / "s.yaml")
    assert from_file == sc.with_scene(baxter, built)
    doc = {"objects": [{"name": "table", "box": list(TABLE_SIZE),
                        "pose": {"xyz": list(TABLE_XYZ), "rpy": [0, 0, 0.1]}}],
           "attached": [{"name": "part", "box": list(BOX_SIZE), "link": BOX_LINK,
                         "pose": {"xyz": list(BOX_XYZ)}, "touch_links": list(TOUCH)}]}  # fmt: skip
    (tmp_path / "s.json").write_text(json.dumps(doc))
    assert dlgjk_jax.load_robot("example:baxter", scene=tmp_path / "s.json") == from_file
    table = from_file.links[from_file.link_index("world/table")]
    part = from_file.links[from_file.link_index("attached/part")]
    assert table.parent == -1 and from_file.links[part.parent].name == BOX_LINK
    assert ("left", "world") in from_file.pairs and ("attached", "world") in from_file.pairs


def test_world_frame_and_base_frame_poses_agree():
    """An obstacle given in the world frame with the robot's base at `base_pose` is the
    obstacle at inv(base_pose) @ pose in the base frame (closed form): same colliders."""
    robot = dlgjk_jax.load_robot("four_arm")
    base = sc.pose_matrix((0.3, -0.2, 0.1), rpy=(0.0, 0.0, 0.7))
    pose = sc.pose_matrix((0.5, 0.1, 0.4), rpy=(0.2, 0.0, 0.0))
    post = sc.shape_points("cylinder", (0.05, 1.0))
    world = sc.with_scene(robot, sc.Scene((sc.Obstacle("post", post, pose),), base_pose=base))
    local = sc.with_scene(
        robot, sc.Scene((sc.Obstacle("post", post, np.linalg.inv(base) @ pose, "base"),))
    )
    i = world.link_index("world/post")
    np.testing.assert_allclose(world.links[i].origin, local.links[i].origin, atol=1e-12)
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, (64, 16)).astype(np.float32)
    np.testing.assert_array_equal(
        dlgjk_jax.exact_check(world, q).collision, dlgjk_jax.exact_check(local, q).collision
    )


def test_a_moveit_scene_file_reads_as_moveit_writes_it(tmp_path):
    """MoveIt's newer text format: the object pose composes with each shape's pose
    (closed form: the box centre at the object's position, the cylinder's axis turned
    by the object's 90-degree yaw)."""
    path = tmp_path / "cell.scene"
    path.write_text(MOVEIT_SCENE)
    scene = read_scene(path)
    assert [o.name for o in scene.obstacles] == ["bench/0", "bench/1", "bench/2"]
    box, cylinder, mesh = scene.obstacles
    np.testing.assert_allclose(box.pose[:3, 3], [0.5, 0, 0.2], atol=1e-7)
    np.testing.assert_allclose(cylinder.pose[:3, 3], [0.5, 0.1, 0.4], atol=1e-6)
    np.testing.assert_allclose(box.pose[:3, 0], [0, 1, 0], atol=1e-6)  # yaw 90 degrees
    np.testing.assert_allclose(np.ptp(box.points, 0), [0.4, 0.2, 0.1], atol=1e-12)
    np.testing.assert_allclose(mesh.pose[:3, 3], [0.5, 0, 0.7], atol=1e-7)
    np.testing.assert_allclose(np.sort(mesh.points, 0)[[0, -1]], [[0, 0, 0], [0.1, 0.1, 0.1]])
    old = "cell\n* bench\n1\nsphere\n0.2\n1 2 3\n0 0 0 1\n0 0 0 0\n.\n"  # older format
    path.write_text(old)
    (ball,) = read_scene(path).obstacles
    np.testing.assert_allclose(ball.pose[:3, 3], [1, 2, 3])


@pytest.mark.parametrize(
    "text, message",
    [
        ("objects:\n  - {name: t, box: [1, 1, 1], pse: {xyz: [0, 0, 0]}}\n", "did you mean 'pose'"),
        ("objets: []\n", "did you mean 'objects'"),
        ("objects:\n  - {name: t, box: [1, 1, 1]}\n  - {name: t, sphere: 0.1}\n", "used twice"),
        ("objects:\n  - {name: t, box: [1, 1, 1], name: u}\n", "duplicate"),
        ("objects:\n  - {name: t, box: [1, -1, 1]}\n", r"objects\[0\]\.box: box size"),
        ("objects:\n  - {name: t, box: [1, 1, .nan]}\n", r"objects\[0\]\.box"),
        ("objects:\n  - {name: t, sphere: 0.1, box: [1, 1, 1]}\n", "exactly one shape"),
        ("objects:\n  - {name: t, mesh: missing.stl}\n", "no such file"),
        ("objects:\n  - {name: t, box: [1, 1, 1], frame: arm}\n", "frame must be one of"),
        ("objects:\n  - {name: t, box: [1, 1, 1], pose: {xyz: [0, 0, 0], quat: [0, 0, 0, 0]}}\n",
         "non-zero"),
        ("attached:\n  - {name: p, box: [1, 1, 1], link: nowhere}\n", "'nowhere' is not in"),
        ("attached:\n  - {name: p, box: [1, 1, 1]}\n", "needs link"),
        ("objects: {name: t}\n", "must be a list"),
        ("- 1\n", "a scene is a mapping"),
    ],
)  # fmt: skip
def test_bad_scene_files_are_one_line_errors(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(RobotFileError, match=message) as err:
        dlgjk_jax.load_robot("four_arm", scene=path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


@pytest.mark.parametrize(
    "text, message",
    [
        ("cell\n* p\n1\nplane\n0 0 1 0\n0 0 0\n0 0 0 1\n0 0 0 0\n.\n", "plane is unbounded"),
        ("cell\n* p\n1\nbox\n1 1\n", "ends before"),
        ("cell\n* p\n1\ntorus\n1 1\n0 0 0\n0 0 0 1\n0 0 0 0\n.\n", "unknown shape 'torus'"),
        ("cell\n+ p\n.\n", "expected '\\*' or '.'"),
        ("cell\n* p\n1\nbox\n1 x 1\n0 0 0\n0 0 0 1\n0 0 0 0\n.\n", "got 'x'"),
    ],
)
def test_bad_moveit_scene_files_are_one_line_errors(tmp_path, text, message):
    path = tmp_path / "bad.scene"
    path.write_text(text)
    with pytest.raises(RobotFileError, match=message) as err:
        read_scene(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_dlgjk_check_takes_a_scene(tmp_path):
    """`--scene` on the command line: the verdicts of the robot with the scene, which
    differ from those without it (a post through the arms' workspace)."""
    scene = tmp_path / "post.yaml"
    scene.write_text("objects:\n  - {name: post, cylinder: [0.3, 3.0], frame: base}\n")
    robot = dlgjk_jax.load_robot("four_arm", scene=scene)
    q = np.random.default_rng(4).uniform(robot.lower, robot.upper, (40, 16))
    csv = path_file(tmp_path / "p.csv", robot, q)
    rc, out, err = run_cli(["check", str(csv), "--scene", str(scene), "--exact", "--json"])
    res = json.loads(out)
    want = dlgjk_jax.exact_check(robot, q).collision
    assert res["collision"] == want.tolist(), err
    plain = dlgjk_jax.exact_check(dlgjk_jax.load_robot("four_arm"), q).collision
    assert (want & ~plain).any(), "the post must add collisions"


JUDGED_CELLS = {
    "baxter": (TABLE_XYZ, BOX_LINK, BOX_XYZ),
    "talos": ((0.6, 0.0, -0.25), "gripper_left_base_link", (0.0, 0.0, -0.1)),
    "tiago_dual": ((0.65, 0.0, 0.45), "hand_left_palm_link", (0.0, 0.0, 0.12)),
}
"""Per robot: where the table is (world frame), the link that carries the box and
where on it; its touch links are every link below the carrier (the hand)."""
HAND_POSE = {"tiago_dual": 0.2}
"""Robots whose hand joints (`hand_*`) are held at this fraction of their range: TIAGo
dual's hands collide with themselves in almost every uniform state (its judge finds 3
of 400 free), too few to bracket contacts with the scene; at a fifth of their range
about 80 % of uniform states are free. It ships no SRDF: the survey's is used."""


def _cell_states(robot, name: str, rng, n: int) -> np.ndarray:
    """(n, n_joints) uniform states, the hand joints held where `HAND_POSE` says."""
    lower, upper = robot.sample_range
    q = rng.uniform(lower, upper, (n, robot.n_joints))
    if name in HAND_POSE:
        hand = np.array([j.startswith("hand_") for j in robot.joint_names])
        q[:, hand] = lower[hand] + HAND_POSE[name] * (upper[hand] - lower[hand])
    return q


def _cell_scene(robot, name: str) -> sc.Scene:
    table_xyz, link, box_xyz = JUDGED_CELLS[name]
    carrier = robot.link_index(link)
    below, touch = {carrier}, []
    for k, lk in enumerate(robot.links):  # parents come first
        if lk.parent in below:
            below.add(k)
            touch.append(lk.name)
    table = sc.Obstacle("table", sc.shape_points("box", TABLE_SIZE), sc.pose_matrix(table_xyz))
    part = sc.Attached("part", sc.shape_points("box", BOX_SIZE), link, sc.pose_matrix(box_xyz),
                       tuple(touch))  # fmt: skip
    return sc.Scene((table,), (part,))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(JUDGED_CELLS))
def test_a_table_and_a_carried_box_are_judged_by_pinocchio(name, tmp_path):
    """0 false "free" on uniform states and on states bisected to within 1e-4 rad of
    a contact with the scene, against the judge of the module docstring; the table and
    the carried box both cause collisions the robot alone does not have."""
    pin = pytest.importorskip("pinocchio")
    coal = pytest.importorskip("coal")
    from dlgjk_jax.judges import PinocchioReference

    srdf = examples.example_srdf(name) or survey_srdf(name, tmp_path)
    bare = dlgjk_jax.load_robot(f"example:{name}", srdf=srdf)
    scene = _cell_scene(bare, name)
    robot = sc.with_scene(bare, scene)
    judge = PinocchioReference(bare, geometry="whole", srdf=srdf)
    _add_scene_to_judge(pin, coal, judge, scene)
    rng = np.random.default_rng(11)
    # its judge tests 5,982 pairs a state (18 ms): half the uniform states
    q = _cell_states(robot, name, rng, 200 if name == "tiago_dual" else 400)
    judged_pairs = judge.collisions(q)  # column 1: the scene's pairs
    hit = judged_pairs.any(1)
    free, colliding = q[~hit], q[judged_pairs[:, 1] & ~judged_pairs[:, 0]]  # by the scene
    assert len(free) >= 5 and len(colliding) >= 5, (len(free), len(colliding))
    near = []
    for k in range(16 if name == "tiago_dual" else 40):  # its judge: 5,982 pairs a state
        lo, hi = free[k % len(free)], colliding[rng.integers(len(colliding))]
        while np.abs(hi - lo).max() > 1e-4:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if judge.collides_any(mid[None])[0] else (mid, hi)
        near += [lo, hi]
    states = np.concatenate([q, near])
    judged = np.concatenate([hit, judge.collides_any(np.array(near))])  # q's judged above
    ours = dlgjk_jax.exact_check(robot, states.astype(np.float32))
    assert not (judged & ~ours.collision).any(), "a false 'free'"
    for group in ("world", "attached"):
        cols = [i for i, p in enumerate(robot.pairs) if group in p]
        assert ours.pair_collision[:, cols].any(), group
    scene_pairs = [i for i, p in enumerate(robot.pairs) if set(p) & {"world", "attached"}]
    alone = dlgjk_jax.exact_check(bare, q.astype(np.float32)).collision
    by_scene = ours.pair_collision[: len(q)][:, scene_pairs].any(1)
    assert (by_scene & ~alone).sum() >= 5


def _add_scene_to_judge(pin, coal, judge, scene):
    """The scene's boxes as coal boxes in the judge's geometry model, with the pairs of
    the module docstring; the judge's data rebuilt."""
    model, geometry = judge.model, judge.geometry
    robot_objects = list(range(len(geometry.geometryObjects)))
    link_of = [model.frames[geometry.geometryObjects[i].parentFrame].name for i in robot_objects]
    (table,) = scene.obstacles
    (part,) = scene.attached
    table_id = geometry.addGeometryObject(
        pin.GeometryObject("table", 0, 0, pin.SE3(table.pose), coal.Box(*TABLE_SIZE))
    )
    frame_id = model.getFrameId(part.link)
    frame = model.frames[frame_id]
    placement = frame.placement * pin.SE3(part.pose)
    part_id = geometry.addGeometryObject(
        pin.GeometryObject("part", frame.parentJoint, frame_id, placement, coal.Box(*BOX_SIZE))
    )
    allowed = {part.link, *part.touch_links}
    for i in robot_objects:
        geometry.addCollisionPair(pin.CollisionPair(i, table_id))
        if link_of[i] not in allowed:
            geometry.addCollisionPair(pin.CollisionPair(i, part_id))
    geometry.addCollisionPair(pin.CollisionPair(table_id, part_id))
    judge.rebuild_geometry_data()
    owner = np.zeros(len(geometry.collisionPairs), int)  # 0: the robot's pairs
    owner[len(judge.pair_owner) :] = 1  # 1: the scene's
    judge.pair_owner = owner


def _post_robot(tmp_path):
    """four_arm with a post through the arms' workspace, and 500 uniform states."""
    scene = tmp_path / "post.yaml"
    scene.write_text("objects:\n  - {name: post, cylinder: [0.3, 3.0], frame: base}\n")
    robot = dlgjk_jax.load_robot("four_arm", scene=scene)
    q = np.random.default_rng(8).uniform(robot.lower, robot.upper, (500, 16)).astype(np.float32)
    world = [i for i, p in enumerate(robot.pairs) if "world" in p]
    arms = [i for i, p in enumerate(robot.pairs) if "world" not in p]
    return robot, q, world, arms


def test_dlgjk_takes_a_scene_with_the_robots_own_models(tmp_path):
    """`DLGJK.pretrained` on four_arm with a scene: the certified models of its arm pairs
    (a scene moves no arm collider) and GJK in every state for the scene's pairs; the
    verdicts are `exact_check`'s."""
    robot, q, world, arms = _post_robot(tmp_path)
    res = dlgjk_jax.DLGJK.pretrained(robot).check(q)
    want = dlgjk_jax.exact_check(robot, q)
    np.testing.assert_array_equal(res.collision, want.collision)
    np.testing.assert_array_equal(res.pair_collision, want.pair_collision)
    assert (res.gjk_calls[world] == len(q)).all()  # the scene's pairs: every state
    assert (res.gjk_calls[arms] < len(q)).all()  # the arm pairs: the models skip some
    assert want.pair_collision[:, world].any()


def test_the_guard_takes_a_scene(tmp_path, kernel, monkeypatch):
    """`Guard.pretrained` with a scene, on both kernels (its direct native call and its
    jitted fallback): the scene's pairs are at risk in every command, and the verdicts
    are `exact_check`'s (computed on the native kernel where it is built)."""
    robot, q, world, arms = _post_robot(tmp_path)
    q = q[:200]
    with native_where_built():
        want = dlgjk_jax.exact_check(robot, q)
    monkeypatch.setenv("DLGJK_NATIVE", "1" if kernel == "native" else "0")
    guard = dlgjk_jax.Guard.pretrained(robot)
    assert guard.pairs[-len(world) :] == tuple(robot.pairs[i] for i in world)
    allowed = np.array([guard.allow(x) for x in q])
    np.testing.assert_array_equal(allowed, ~want.collision)
    assert guard.at_risk(q[0])[-len(world) :].all()  # no model: always at risk
    post_only = want.pair_collision[:, world].any(1) & ~want.pair_collision[:, arms].any(1)
    assert post_only.any() and not allowed[post_only].any()  # refused for the post alone
