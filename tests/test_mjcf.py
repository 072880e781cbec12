"""MJCF robots read through MuJoCo's own compiler, judged by MuJoCo.

- The pair rule (`robots.mjcf_pairs`) against MuJoCo's own contacts with every margin
  made large (`mujoco_judge.mujoco_tested_pairs`), on robosuite's robots and a model
  that uses `<exclude>`, `<pair>` and the bitmasks.
- The link frames against `mj_kinematics` (multi-joint bodies, anchors, `ref`, slide
  joints, degrees, euler angles, `fromto`).
- Each collider contains its geom: points on the geom's surface, in closed form.
- The rule: 0 states called free that MuJoCo's `mj_geomDistance` (float64, on its own
  geoms) finds colliding, on uniform states and states bisected to within 1e-4 rad of
  contact from both sides, on both kernels, for robosuite's Baxter and the test model.
- Hostile files: one-line errors naming the file and the element.
"""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="MuJoCo is in the 'test' extra")

import dlgjk_jax  # noqa: E402
from dlgjk_jax._src.bench.conservativeness import CONTACT_RAD, bisect_to_boundary  # noqa: E402
from dlgjk_jax._src.mujoco_judge import MujocoJudge, mujoco_tested_pairs  # noqa: E402
from dlgjk_jax._src.robots.kinematics import forward_kinematics  # noqa: E402
from dlgjk_jax._src.robots.mjcf_pairs import geom_pairs  # noqa: E402
from dlgjk_jax._src.robots.types import RobotFileError  # noqa: E402

from .helpers import run_json  # noqa: E402
from .robot_files import MJCF_ARMS, MJCF_TWIN  # noqa: E402

ROBOSUITE = ("baxter", "tiago", "ur5e", "panda", "sawyer", "jaco", "spot_arm")
"""robosuite's robots without free joints, whose filter is compared with MuJoCo's."""


@pytest.fixture(scope="module")
def twin_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("mjcf") / "twin.xml"
    path.write_text(MJCF_TWIN)
    return path


def _robosuite_file(name):
    from dlgjk_jax._src.robots.mjcf_models import robosuite_mjcf

    try:
        return robosuite_mjcf(name)
    except ImportError as err:
        pytest.skip(str(err))


def _uniform(robot, rng, n):
    lo, hi = robot.sample_range
    return rng.uniform(lo, hi, (n, robot.n_joints))


def test_the_pair_rule_is_mujocos(twin_file):
    models = [mujoco.MjModel.from_xml_path(str(twin_file))]
    models += [mujoco.MjModel.from_xml_path(str(_robosuite_file(n))) for n in ROBOSUITE]
    rng = np.random.default_rng(3)
    for model in models:
        states = rng.uniform(-1, 1, (4, model.nq))
        assert set(geom_pairs(model)) == mujoco_tested_pairs(model, states)
    twin = models[0]
    pairs = set(geom_pairs(twin))
    gid = {twin.geom(g).name: g for g in range(twin.ngeom)}
    assert tuple(sorted((gid["left_bar"], gid["left_post"]))) in pairs  # <pair> beats the parent
    assert tuple(sorted((gid["right_bar"], gid["right_post"]))) not in pairs  # parent filter
    assert not any(gid["ghost"] in p for p in pairs)  # contype = conaffinity = 0


def test_link_frames_are_mujocos(twin_file, rng):
    for path, arms in ((twin_file, MJCF_ARMS), (_robosuite_file("baxter"), None)):
        robot = dlgjk_jax.load_robot(path, arms=arms or {"left": "left_*", "right": "right_*"})
        judge = MujocoJudge(robot)
        q = _uniform(robot, rng, 16)
        frames = np.asarray(forward_kinematics(robot, np.asarray(q, np.float64)))
        for b, row in enumerate(q):
            judge.data.qpos[judge.qpos_adr] = row
            mujoco.mj_kinematics(judge.model, judge.data)
            for i, link in enumerate(robot.links):
                if "/" in link.name:  # a joint's own frame inside a multi-joint body
                    continue
                body = judge.model.body(link.name).id
                np.testing.assert_allclose(frames[b, i, :3, 3], judge.data.xpos[body], atol=1e-12)
                xmat = judge.data.xmat[body].reshape(3, 3)
                np.testing.assert_allclose(frames[b, i, :3, :3], xmat, atol=1e-12)


def _surface(model, g, rng, n=400):
    """(n, 3) points on geom g's surface in its own frame, from its closed form."""
    size = model.geom_size[g]
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    kind = int(model.geom_type[g])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return size[0] * u
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return size[:3] * u
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return size[:3] * np.sign(u)  # corners
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.where(u[:, 2:3] >= 0, size[1], -size[1])
        return size[0] * u + np.concatenate([0 * u[:, :2], z], axis=1)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        rim = size[0] * u[:, :2] / np.linalg.norm(u[:, :2], axis=1, keepdims=True)
        return np.concatenate([rim, size[1] * np.sign(u[:, 2:3])], axis=1)
    mesh = model.geom_dataid[g]
    start = model.mesh_vertadr[mesh]
    return np.asarray(model.mesh_vert[start : start + model.mesh_vertnum[mesh]], float)


def test_colliders_contain_their_geoms(twin_file, rng):
    from scipy.spatial import ConvexHull

    robot = dlgjk_jax.load_robot(twin_file, arms=MJCF_ARMS)
    judge = MujocoJudge(robot)
    model, data = judge.model, judge.data
    mujoco.mj_kinematics(model, data)  # at qpos0
    frames = np.asarray(forward_kinematics(robot, model.qpos0[judge.qpos_adr]))
    kinds = set()
    for c in robot.colliders:
        g = judge.geom(c.name)
        kinds.add(int(model.geom_type[g]))
        world = c.points @ frames[c.link, :3, :3].T + frames[c.link, :3, 3]
        facets = ConvexHull(world).equations
        local = _surface(model, g, rng)
        points = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        assert (points @ facets[:, :3].T + facets[:, 3]).max() < 1e-9, c.name
    assert len(kinds) == 6  # box, sphere, capsule, cylinder, ellipsoid, mesh


def _never_false_free(robot, rng, uniform, segments):
    """Uniform states and both boundaries (ours, MuJoCo's), to within `CONTACT_RAD`."""
    judge = MujocoJudge(robot)
    q = _uniform(robot, rng, uniform)
    hit = judge.colliding(q)
    ours = np.asarray(dlgjk_jax.exact_collides(robot, q.astype(np.float32)))
    assert not (hit & ~ours).any(), "MuJoCo finds colliding states we call free"
    free_q, hit_q = q[~ours][:segments], q[ours][:segments]
    k = min(len(free_q), len(hit_q))
    assert k >= 8
    last_free, _ = bisect_to_boundary(robot, free_q[:k], hit_q[:k])  # our boundary
    assert not judge.colliding(last_free).any()
    lo, hi = q[~hit][:k], q[hit][:k]  # the judge's boundary
    while np.abs(hi - lo).max() > CONTACT_RAD:
        mid = (lo + hi) / 2
        inside = judge.colliding(mid)
        hi, lo = np.where(inside[:, None], mid, hi), np.where(inside[:, None], lo, mid)
    assert np.asarray(dlgjk_jax.exact_collides(robot, hi.astype(np.float32))).all()
    alarms = ours & ~hit
    print(f"{robot.name}: false alarms {alarms.sum()} of {(~hit).sum()} free states")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["baxter", "two_panda"])
def test_robosuite_robots_are_never_free_where_mujoco_collides(name, rng):
    _robosuite_file(name)  # skips without robosuite
    robot = dlgjk_jax.load_robot(f"robosuite:{name}")  # the native kernel (the twin: both)
    assert robot.arm_names[:2] == ("left", "right")
    _never_false_free(robot, rng, uniform=1500, segments=48)


def test_the_twin_is_never_free_where_mujoco_collides(twin_file, kernel, rng):
    robot = dlgjk_jax.load_robot(twin_file, arms=MJCF_ARMS)
    assert ("left", "right") in robot.pairs and ("body", "left") not in robot.pairs
    _never_false_free(robot, rng, uniform=1500, segments=48)


def _edited(tmp_path, old, new):
    assert old in MJCF_TWIN
    path = tmp_path / "edited.xml"
    path.write_text(MJCF_TWIN.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("<worldbody>", "<worldbody><bad", "MuJoCo cannot compile it"),
        ('<joint name="left_roll" axis="1 1 0"/>', '<joint name="left_roll" type="ball"/>',
         "joint 'left_roll' of body 'left_hand': a ball joint"),
        ('<geom name="table" type="box" size="0.3 0.3 0.02"', '<geom name="table" type="plane"'
         ' size="0.3 0.3 0.02"', "geom 'table' of body 'world': a plane geom"),
        ('range="-0.05 0.05" ref="0.01"', 'ref="0.01"', "joint 'left_lift': a slide joint needs"),
    ],
)  # fmt: skip
def test_hostile_mjcf_files_are_one_line_errors(tmp_path, old, new, message):
    path = _edited(tmp_path, old, new)
    with pytest.raises(RobotFileError) as info:
        dlgjk_jax.load_robot(path, arms=MJCF_ARMS)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_mjcf_options_are_checked(twin_file, tmp_path):
    with pytest.raises(RobotFileError, match="needs arms"):
        dlgjk_jax.load_robot(twin_file)
    with pytest.raises(RobotFileError, match="apply to URDF robots only"):
        dlgjk_jax.load_robot(twin_file, arms=MJCF_ARMS, srdf=tmp_path / "x.srdf")
    with pytest.raises(RobotFileError, match="no body matches 'middle_[*]'"):
        dlgjk_jax.load_robot(twin_file, arms={**MJCF_ARMS, "middle": "middle_*"})
    with pytest.raises(RobotFileError, match="no such MJCF file"):
        dlgjk_jax.load_robot(tmp_path / "missing.xml", arms=MJCF_ARMS)


def test_the_cli_checks_an_mjcf_path(twin_file, tmp_path, rng):
    robot = dlgjk_jax.load_robot(twin_file, arms=MJCF_ARMS)
    q = _uniform(robot, rng, 40)
    csv = tmp_path / "path.csv"
    csv.write_text(",".join(robot.joint_names) + "\n"
                   + "\n".join(",".join(f"{v:.9g}" for v in row) for row in q) + "\n")  # fmt: skip
    rc, out = run_json(["check", str(csv), "--robot", str(twin_file), "--arms", "left=left_*",
                        "--arms", "right=right_*"])  # fmt: skip
    colliding = MujocoJudge(robot).colliding(np.loadtxt(csv, delimiter=",", skiprows=1))
    ours = np.asarray(out["collision"], bool)
    assert colliding.any() and (~colliding).any()
    assert not (colliding & ~ours).any() and rc == (3 if ours.any() else 0)


def test_bench_peers_agrees_with_mujoco(twin_file):
    rc, out = run_json(["bench", "peers", "--robot", str(twin_file), "--arms", "left=left_*",
                        "--arms", "right=right_*", "--urdf-robot", "none", "--states", "300",
                        "--mjx-states", "0"])  # fmt: skip
    assert rc == 0 and out["false_free"] == 0 and 0 < out["colliding_fraction"] < 1
    assert out["collider_pairs"] == out["mujoco_pairs"]  # the whole robot: MuJoCo's pairs
    assert out["dlgjk_collides_per_s"] > 0 and out["mujoco_per_s"] > 0


def test_menagerie_models_load_from_its_checkout_or_are_one_line_errors(
    twin_file, tmp_path, monkeypatch
):
    pytest.importorskip("mujoco_menagerie")
    (tmp_path / "aloha").mkdir()
    (tmp_path / "aloha" / "aloha.xml").write_text(twin_file.read_text())  # a stand-in
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    robot = dlgjk_jax.load_robot("menagerie:aloha", arms=MJCF_ARMS)
    assert robot.source == str(tmp_path / "aloha" / "aloha.xml") and robot.n_collider_pairs
    with pytest.raises(RobotFileError, match="menagerie:aloha/nope: .*no entry point 'nope'"):
        dlgjk_jax.load_robot("menagerie:aloha/nope", arms=MJCF_ARMS)
    with pytest.raises(RobotFileError, match="menagerie:alohha: Unknown robot .*'aloha'"):
        dlgjk_jax.load_robot("menagerie:alohha", arms=MJCF_ARMS)
    monkeypatch.delenv("MENAGERIE_ROOT")
    monkeypatch.setenv("MENAGERIE_CACHE_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("MENAGERIE_BASE_URL", "http://127.0.0.1:9")  # nothing listens
    with pytest.raises(RobotFileError, match="menagerie:aloha: "):
        dlgjk_jax.load_robot("menagerie:aloha", arms=MJCF_ARMS)
