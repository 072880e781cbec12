"""Real dual-arm robots (Baxter, PR2, from example-robot-data) against Pinocchio + coal
on our hulls (tests/test_example_robots.py judges every example robot on its original
geometry).

Pinocchio reads the same URDF with its own parser and kinematics; its geometry model
holds our hulls on the same links with the same collider pairs
(`dlgjk_jax.judges.PinocchioReference`).
Needs Pinocchio (in the `test` and `robots` extras); skipped without it.
"""

import re

import numpy as np
import pytest

pin = pytest.importorskip(
    "pinocchio", reason="Pinocchio is in the 'test' extra: pip install -e '.[test]'"
)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import dlgjk_jax  # noqa: E402
from dlgjk_jax._src.bench.timing import VERDICT_TOLERANCE_M  # noqa: E402
from dlgjk_jax._src.checking.motions import DISTANCE_ABSOLUTE_ERROR, certified_clearance  # noqa: E402
from dlgjk_jax._src.geometry.gjk_distance import RELATIVE_GAP_EPS  # noqa: E402
from dlgjk_jax._src.geometry.native_library import native_available, native_unavailable_reason  # noqa: E402
from dlgjk_jax._src.robots import examples  # noqa: E402
from dlgjk_jax._src.robots.kinematics import link_poses  # noqa: E402
from dlgjk_jax._src.robots.robot_data import example_robots_folder  # noqa: E402
from dlgjk_jax.judges import PinocchioReference  # noqa: E402

pytestmark = pytest.mark.slow  # minutes of compilation or training

try:
    example_robots_folder()
except ImportError as err:
    pytest.skip(str(err), allow_module_level=True)

STATES = 10_000


ARMS_ONLY = {"pairs": "arms", "srdf": False}
"""Arm against arm, no SRDF: the pair counts of the arms alone."""


@pytest.fixture(scope="module")
def baxter():
    return examples.example_robot("baxter", **ARMS_ONLY)


@pytest.fixture(scope="module")
def reference(baxter):
    return PinocchioReference(baxter)


@pytest.fixture(scope="module", params=["baxter", "pr2"])
def real(request):
    """(robot, reference): Baxter (primitives) and PR2 (meshes, mimic fingers, a torso
    lift shared by both arms), whole robots with their SRDFs, as loaded by default."""
    robot = examples.example_robot(request.param)
    return robot, PinocchioReference(robot)


def test_pr2_loads_with_its_shared_torso_and_mimic_fingers():
    pr2 = examples.example_robot("pr2", **ARMS_ONLY)
    assert pr2.n_joints == 17 and len(pr2.collider_pairs("left", "right")) == 169
    torso = pr2.joint_names.index("torso_lift_joint")
    assert pr2.arm_joints()[:, torso].all()  # moves both arms
    fingers = [lk for lk in pr2.links if lk.name == "l_gripper_r_finger_link"]
    assert pr2.joint_names[fingers[0].joint] == "l_gripper_l_finger_joint"  # mimic


def test_baxter_loads_with_its_arm_groups(baxter):
    """Each arm from the shoulder to the fingertips: 7 joints and a prismatic finger
    (its twin is a mimic joint), 17 colliders."""
    assert baxter.n_joints == 16
    arms = {n[:-3] for n in baxter.joint_names[:14]}
    assert arms == {"left", "right"}
    assert baxter.joint_names[14:] == ("l_gripper_l_finger_joint", "r_gripper_l_finger_joint")
    assert len(baxter.colliders) == 34
    assert len(baxter.collider_pairs("left", "right")) == 289
    assert all(4 <= len(c.points) <= 64 for c in baxter.colliders)


@pytest.mark.parametrize("backend", ["jax", "native"])
def test_forward_kinematics_equals_pinocchio(real, rng, backend):
    """Every link's pose, float64, against Pinocchio: `forward_kinematics` and the
    native lowering of `kinematics.link_poses`."""
    robot, reference = real
    q = rng.uniform(*robot.sample_range, (30, robot.n_joints))
    if backend == "jax":
        ours = np.asarray(dlgjk_jax.forward_kinematics(robot, q))  # float64 (conftest)
        rot, trans = ours[..., :3, :3], ours[..., :3, 3]
    else:
        if not native_available():
            pytest.skip(native_unavailable_reason())
        every = range(len(robot.links))
        fn = jax.jit(jax.vmap(lambda x: link_poses(robot, x, every, backend="native")))
        rot, trans = (np.asarray(a) for a in fn(jnp.asarray(q, jnp.float64)))
    data = reference.model.createData()
    for s in range(len(q)):
        pin.framesForwardKinematics(reference.model, data, reference.pin_configuration(q[s]))
        for i, link in enumerate(robot.links):
            placement = data.oMf[reference.model.getFrameId(link.name)]
            np.testing.assert_allclose(rot[s, i], placement.rotation, atol=1e-12)
            np.testing.assert_allclose(trans[s, i], placement.translation, atol=1e-12)


@pytest.fixture(scope="module")
def judged(real):
    """(q, distance, collision) of STATES random states by the float64 judge, once per
    robot for both kernels."""
    robot, reference = real
    q = np.random.default_rng(12345).uniform(*robot.sample_range, (STATES, robot.n_joints))
    return q, reference.distances(q).min(1), reference.collides_any(q)


def test_verdicts_equal_pinocchio_on_10000_random_states(real, judged, kernel):
    """float32 exact_check against computeDistances and computeCollisions: verdicts
    equal wherever the reference distance is farther than VERDICT_TOLERANCE_M from
    zero; free states' distances within GJK's relative gap + the absolute allowance."""
    robot, _ = real
    q, dist, coll = judged
    if kernel == "jax":  # the fallback runs at a tenth of the native rate: a quarter of them
        q, dist, coll = q[: STATES // 4], dist[: STATES // 4], coll[: STATES // 4]
    res = dlgjk_jax.exact_check(robot, q.astype(np.float32))
    assert 25 < coll.sum() < len(q) - 25  # both verdicts are exercised
    # float32 GJK that stops short of its gap criterion (rounding makes it cycle) says
    # "collision" by the safety rule: a false alarm, allowed, and rare (PR2: 1 state in
    # 10,000 at seed 12345, at 0.218 m; float64 converges there). Baxter has none.
    alarms = ~res.converged
    assert alarms.mean() < 1e-3 and np.all(res.collision[alarms])
    assert robot.name != "baxter" or not alarms.any()
    # coal's computeCollisions can miss an overlap its own computeDistances measures
    # (Baxter at seed 12345: 1 state, 15.5 mm deep, with 256-vertex hulls): there the
    # judge contradicts itself, and "collision" is the verdict (either judge collides)
    peer_split = (dist < 0) != coll
    assert peer_split.sum() <= 2 and np.all(res.collision[peer_split])
    clear = (np.abs(dist) > VERDICT_TOLERANCE_M) & ~alarms & ~peer_split
    np.testing.assert_array_equal(res.collision[clear], coll[clear])
    assert not np.any(~res.collision & coll)  # no free verdict where coal collides
    free = ~res.collision
    err = np.abs(res.distance[free] - dist[free])
    rel = RELATIVE_GAP_EPS * np.finfo(np.float32).eps  # GJK's relative gap criterion
    assert np.all(err <= rel * dist[free] + DISTANCE_ABSOLUTE_ERROR)
    # the clearance every motion proof rests on is below Pinocchio's distance
    lower = certified_clearance(res.pair_lower_bound, res.pair_collision).min(-1)
    assert np.all(lower <= dist)


def test_srdf_disables_the_pairs_pinocchio_removes(reference, tmp_path):
    """Our SRDF reading against pinocchio.removeCollisionPairs on the same geometry."""
    srdf = examples.example_srdf("baxter")
    ours = examples.example_robot("baxter", pairs="arms", srdf=True)
    model, geometry = reference.model, reference.geometry.copy()
    pin.removeCollisionPairs(model, geometry, str(srdf))
    theirs = {
        frozenset((geometry.geometryObjects[p.first].name, geometry.geometryObjects[p.second].name))
        for p in geometry.collisionPairs
    }
    names = {
        frozenset((f"{ours.colliders[i].arm}/{ours.colliders[i].name}",
                   f"{ours.colliders[j].arm}/{ours.colliders[j].name}"))
        for i, j in ours.collider_pairs("left", "right")
    }  # fmt: skip
    assert len(theirs) < 289
    assert names == theirs


def test_original_geometry_reads_meshes_relative_to_the_urdf(tmp_path):
    """A mesh given by a path relative to the URDF (as `robot_from_urdf` reads it) is
    read by the original-geometry reference too, with no --package-dir; a missing one
    fails at once, naming the URDF."""
    trimesh = pytest.importorskip("trimesh")
    from .robot_files import ARMS, TWO_ARMS

    (tmp_path / "meshes").mkdir()
    trimesh.creation.icosphere(subdivisions=2, radius=0.05).export(tmp_path / "meshes/hand.stl")
    path = tmp_path / "twin.urdf"
    text = TWO_ARMS.replace('<sphere radius="0.05"/>', '<mesh filename="meshes/hand.stl"/>')
    text = re.sub(r"(<limit [^/]*)/>", r'\1 effort="1" velocity="1"/>', text)  # for urdfdom
    path.write_text(text)
    robot = dlgjk_jax.robot_from_urdf(path, arms=ARMS)
    original = PinocchioReference(robot, geometry="original")
    names = [o.name for o in original.geometry.geometryObjects]
    assert any(n.startswith("l_hand") for n in names), names
    assert len(original.pair_owner) > 0
    (tmp_path / "meshes/hand.stl").unlink()
    with pytest.raises(ValueError, match="twin.urdf: Pinocchio cannot read"):
        PinocchioReference(robot, geometry="original")


@pytest.mark.parametrize("geometry", ["ours", "original", "whole"])
def test_collides_any_is_the_any_of_every_pairs_verdict(baxter, geometry):
    """`collides_any` (computeCollisions stopping at a state's first colliding pair), the
    judge most tests call, against `collisions` (every pair tested and read) on uniform
    states and the states bisected to within 1e-4 rad of the judge's contact boundary;
    on the original geometry also against each state judged alone, in reverse order (a
    verdict that does not depend on the states judged before)."""
    srdf = examples.example_srdf("baxter") if geometry == "whole" else None
    judge = PinocchioReference(baxter, geometry=geometry, srdf=srdf)
    rng = np.random.default_rng(8)
    q = rng.uniform(*baxter.sample_range, (300, baxter.n_joints))
    hit = judge.collisions(q).any(1)
    k = min(hit.sum(), (~hit).sum(), 20)
    lo, hi = q[~hit][:k], q[hit][:k]
    for _ in range(15):
        mid = 0.5 * (lo + hi)
        mid_hit = judge.collisions(mid).any(1)[:, None]
        lo, hi = np.where(mid_hit, lo, mid), np.where(mid_hit, mid, hi)
    states = np.concatenate([q, lo, hi])
    expected = judge.collisions(states).any(1)
    assert 20 < expected.sum() < len(states) - 20
    np.testing.assert_array_equal(judge.collides_any(states), expected)
    if geometry != "ours":  # on our hulls coal carries a support vertex hint over
        alone = [judge.collisions(x[None]).any() for x in states[::-1]][::-1]
        np.testing.assert_array_equal(alone, expected)
    assert not expected[len(q) : len(q) + len(lo)].any() and expected[len(q) + len(lo) :].all()
