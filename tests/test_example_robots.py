"""Every example robot by name, judged by Pinocchio + coal on the URDF's original
collision geometry (boxes, cylinders, spheres, triangle meshes as Pinocchio builds
them), not on our hulls.

Our hulls contain the original shapes, so every state in which the original geometry
of two arms collides must be "collision" for us: on uniform states, and on states
bisected (by the judge) to within a few tenths of a millimetre of contact. These sweeps
load arm against arm (`ARMS_ONLY`), which covers every arm mesh of every robot;
tests/test_whole_robot.py judges the whole robot, body and SRDF included.
Needs the `robots` extra; skipped without it.
"""

import json
import warnings

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="Pinocchio and example-robot-data are in the 'test' extra")

import dlgjk_jax  # noqa: E402
from dlgjk_jax import cli  # noqa: E402
from dlgjk_jax._src.robots import examples  # noqa: E402
from dlgjk_jax._src.robots.robot_data import example_robots_folder  # noqa: E402
from dlgjk_jax.judges import PinocchioReference  # noqa: E402

from .helpers import path_file, run_cli

pytestmark = pytest.mark.slow

try:
    example_robots_folder()
except ImportError as err:
    pytest.skip(str(err), allow_module_level=True)

UNIFORM = 3000  # judged uniform states (our check sees the first CHECKED of them)
CHECKED = 600
NEAR = 120  # segments bisected towards contact
BISECTIONS = 14
ARMS_ONLY = {"pairs": "arms", "srdf": False}


def near_contact(ref, q_free, q_hit, steps: int = BISECTIONS):
    """(colliding side, free side), each (n, n_joints): the judge's own contact
    bracketed along each segment from a free to a colliding state."""
    lo, hi = q_free.copy(), q_hit.copy()
    for _ in range(steps):
        mid = (lo + hi) / 2
        hit = ref.collides_any(mid)
        hi = np.where(hit[:, None], mid, hi)
        lo = np.where(hit[:, None], lo, mid)
    return hi, lo


@pytest.mark.parametrize("name", sorted(examples.EXAMPLE_ROBOTS))
def test_example_robot_never_calls_a_colliding_state_free(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the arms cover the hands: nothing unclaimed
        robot = examples.example_robot(name, **ARMS_ONLY)
    ref = PinocchioReference(robot, geometry="original")
    rng = np.random.default_rng(0)
    q = rng.uniform(*robot.sample_range, (UNIFORM, robot.n_joints))
    hit = ref.collides_any(q)
    free_q, hit_q = q[~hit], q[hit]
    assert len(hit_q) >= 3, f"{name}: too few colliding uniform states to bracket contact"
    k = min(NEAR, len(hit_q), len(free_q))
    sides = near_contact(ref, free_q[:k], hit_q[rng.integers(0, len(hit_q), k)])
    states = np.concatenate([q[:CHECKED], *sides])
    theirs = ref.collisions(states)
    ours = dlgjk_jax.exact_check(robot, states.astype(np.float32))
    false_free = theirs & ~ours.pair_collision
    assert not false_free.any(), f"{name}: {false_free.any(1).sum()} colliding states called free"
    # The bracket's colliding side collided when the bisection judged it; coal's GJK
    # warm-starts from the previous query, so micrometres from contact a second look
    # in another order may differ: the first verdict counts as well.
    assert ours.collision[CHECKED : CHECKED + k].all(), f"{name}: a bracketed contact called free"


def test_every_example_robot_is_listed_by_the_cli(capsys):
    # the listing does not depend on the colliders' vertex bound: a small one loads fast
    for name in examples.EXAMPLE_ROBOTS:
        args = ["robot", "--robot", f"example:{name}", "--json", "--samples", "0"]
        assert cli.main([*args, "--max-vertices", "16"]) == 0
        out = capsys.readouterr().out
        assert '"below": "left"' not in out and '"below": "right"' not in out, name


def test_every_command_takes_example_talos(tmp_path):
    """`--robot example:talos` on every command: it runs, or says in one line why not.
    `check`'s verdicts are judged by Pinocchio on the original geometry."""
    talos = ["--robot", "example:talos", "--no-progress"]
    robot = examples.example_robot("talos")
    ref = PinocchioReference(robot, geometry="original")
    rng = np.random.default_rng(1)
    q = rng.uniform(*robot.sample_range, (400, robot.n_joints))
    hit = ref.collides_any(q)
    q = np.concatenate([q[hit][:20], q[~hit][:20]])
    csv = path_file(tmp_path / "talos.csv", robot, q)
    rc, out, _ = run_cli(["check", str(csv), *talos, "--json"])
    res = json.loads(out)
    assert res["checker"] == "exact" and rc == (3 if hit.any() else 0)
    ours = np.array(res["collision"], bool)
    assert not (ref.collides_any(q) & ~ours).any()  # no false "free"
    runs = {
        "robot": ["robot"],
        "figure": ["figure", "--out", str(tmp_path / "talos.png")],
        # sizes in one padded batch size (256), so the commands share compiled kernels
        "dataset": ["dataset", "--samples", "256", "--out", str(tmp_path)],
        "bench urdf": ["bench", "urdf", "--states", "256", "--boundary", "4", "--json"],
        "bench gjk": ["bench", "gjk", "--queries", "100", "--states", "256"],  # text output
    }
    for name, args in runs.items():
        rc, out, err = run_cli([*args, *talos])
        assert rc == 0 and out, (name, err)
    sizes = ["--train-states", "256", "--calibrate-states", "256", "--holdout-states", "256"]
    short = ["--epochs", "1", "--hard-rounds", "0", "--batch-size", "8"]  # a run, not a fit
    rc, out, err = run_cli(["train", *sizes, *short, "--out-dir", str(tmp_path), *talos])
    model = tmp_path / "talos_left-right.dlnet"
    assert (rc, model.is_file()) in ((0, True), (3, False)), err  # written only if it passed
    for args in (["demo"], ["verify"], ["bench", "paper"], ["bench", "guard"], ["bench", "dlnet"]):
        rc, _, err = run_cli([*args, *talos])
        assert rc == 2 and err.count("\n") == 1 and "--robot example:talos " in err, (args, err)


@pytest.mark.parametrize("name", sorted(examples.EXAMPLE_ROBOTS))
def test_arms_hold_every_collision_element_their_own_joints_move(name):
    """Coverage judged by Pinocchio's tree, not by our unclaimed-link rule: every
    original collision element moved by a joint that moves one arm's colliders and no
    other arm's lies on a link of that arm."""
    robot = examples.example_robot(name, **ARMS_ONLY)
    ref = PinocchioReference(robot, geometry="original")
    model = ref.model
    joint_of = {lk.name: model.frames[model.getFrameId(lk.name)].parentJoint for lk in robot.links}
    supports = {}
    for c in robot.colliders:
        supports.setdefault(c.arm, set()).update(model.supports[joint_of[robot.links[c.link].name]])
    links = {a: {robot.links[c.link].name for c in robot.colliders if c.arm == a} for a in supports}
    for arm, joints in supports.items():
        own = joints - set().union(*(j for a, j in supports.items() if a != arm)) - {0}
        moved = set().union(*(set(model.subtrees[j]) for j in own))
        for obj in ref.geometry.geometryObjects:
            if obj.parentJoint in moved:
                link = model.frames[obj.parentFrame].name
                assert link in links[arm], f"{name}: {obj.name} on {link} moves with {arm}"


# PR2 states (float32) where a GJK whose search direction was lam @ vertices did not
# converge, or converged with its lower bound opened by that direction's rounding:
# "collision" although coal puts the arms 2.4e-5 to 1.5e-3 m apart (the first ten), and
# two overlapping states where it did not converge (the last two).
PR2_HARD_STATES = np.array(
    """
    0.1871074 -0.49065378 1.027211 -3.2900176 -3.0116878 -1.1612252
    -1.2798218 -2.3377802 0.01904375 -0.41397506 0.8563003 2.4022932
    2.6388876 -2.2813027 -1.9561251 1.1509292 0.05966964

    0.06435483 -1.2628038 1.3234086 -2.8007004 -1.5025239 -2.3163009
    -0.45345703 0.8173709 0.2991842 1.402773 -0.29907107 -0.3777758
    -2.0401351 -0.038544726 -0.14823431 2.6866913 0.03618882

    0.09306643 -0.032274585 0.16818419 -3.4122322 -1.5330756 -0.6081275
    -2.0576463 -0.5861975 0.061320085 0.38167056 1.2715336 2.415509
    -1.4214728 -1.9417415 -2.0251741 -1.0696043 0.46058452

    0.0739691 -0.9020706 1.1656723 -2.5749998 2.3840818 -2.2113361
    -0.40724376 -1.2129344 0.42598778 1.8138845 1.3218713 0.36698353
    -1.6227996 -1.4959376 -1.920368 2.0700703 0.4475481

    0.042258374 -0.7963779 -0.09779145 -3.4284773 2.3951406 -1.9969488
    -1.9627705 -0.5154366 0.037652884 -0.7126486 0.28494802 2.7440164
    1.8825345 -2.2012541 -1.8148115 -0.7712735 0.26614094

    0.07217756 0.11578664 0.72565067 0.49720582 1.0948559 -0.11780907
    -0.28372753 3.1101015 0.323605 -0.7130241 1.395456 -0.3785308
    1.4221413 -0.9232964 -1.2895033 2.2457998 0.21246873

    0.014939194 0.61805224 1.2158285 -3.159306 2.1625733 -2.2905054
    -0.6971906 -0.5850665 0.40085888 -0.15370959 0.2784445 0.60562044
    0.51894844 -1.2712678 -1.3799576 0.799394 0.2638231

    0.29072568 -2.1574433 0.53105843 -2.5653212 -0.8720461 -0.8877483
    -1.2565458 0.4579644 0.0533506 -0.39942953 -0.30570334 2.5176656
    -0.39760348 -2.317038 -1.1859473 3.1095572 0.5115687

    0.02199547 0.53881127 0.9719861 -0.96386194 -1.8735365 -1.8038365
    -1.0731071 2.570274 0.24108195 1.9509058 1.094185 2.4035583
    -0.6693442 -1.0707988 -0.94670814 -0.043234557 0.44509047

    0.283414 -1.8397115 -0.013337818 -3.6993394 0.80265164 -1.4550862
    -1.094581 1.9424046 0.111785516 0.06705687 0.453526 2.075185
    1.7407339 -2.1210084 -0.23933661 -0.20352045 0.033637706

    0.23812439 0.157932 -0.19518079 -1.8347766 -2.0918915 -0.88831234
    -1.6497355 -2.8870347 0.29733017 -0.64953834 0.23647009 0.5274824
    2.305504 -1.540672 -0.88082576 0.10814768 0.5116349

    0.076090336 0.11549525 0.40939808 -2.2413957 -0.73840016 -1.564501
    -0.26771432 1.2091955 0.23172532 -0.69990176 -0.43100503 2.3754723
    -1.9668695 -0.97243506 -0.107588276 0.7392868 0.45637926
    """.split(),
    np.float32,
).reshape(-1, 17)


def test_pr2_near_contact_states_are_certified_free():
    """On PR2's mesh hulls, the replayed hard states plus 256 uniform ones, judged by coal
    (float64, our hulls, Pinocchio's kinematics): every state coal puts more than the free
    tolerance plus GJK's gap tolerance apart comes back free and converged, every overlap
    comes back "collision", and no state that did not converge is free. (Arm against
    arm: the hard states were found on those pairs.)"""
    robot = examples.example_robot("pr2", **ARMS_ONLY)
    rng = np.random.default_rng(2)
    sample = rng.uniform(*robot.sample_range, (256, robot.n_joints))
    states = np.concatenate([PR2_HARD_STATES, sample]).astype(np.float32)
    coal_min = PinocchioReference(robot).distances(states.astype(np.float64)).min(1)
    ours = dlgjk_jax.exact_check(robot, states)
    margin = 1e-5 + 64 * np.finfo(np.float32).eps  # free tolerance + gap tolerance at 1 m
    hard = len(PR2_HARD_STATES)
    assert (coal_min[:10] > margin).all() and (coal_min[10:hard] < 0).all()  # the judge agrees
    apart = coal_min > margin
    assert (~ours.collision & ours.converged)[apart].all(), np.flatnonzero(apart & ours.collision)
    assert ours.collision[coal_min <= 0].all()
    assert ours.collision[~ours.converged].all()
    assert ours.converged[:hard].all()


def test_the_shipped_dual_panda_cell_is_what_the_tool_writes():
    """`robots/cells/dual_panda.*` equal `tools/dual_cell.py`'s output on the installed
    example-robot-data (not a stale copy), and the cell's two arms are the Panda twice:
    each copy's link poses at a state equal Pinocchio's on the single Panda's URDF,
    moved by its mount (the mimic finger set by hand)."""
    import importlib.util
    import pathlib

    pin = pytest.importorskip("pinocchio")
    root = pathlib.Path(__file__).parent.parent
    spec = importlib.util.spec_from_file_location("dual_cell", root / "tools" / "dual_cell.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    for file, text in tool.cell_files("panda", 0.6).items():
        assert (examples.CELLS / file).read_text() == text, file
    robot = examples.example_robot("dual_panda")

    panda = example_robots_folder() / "panda_description/urdf/panda.urdf"
    single = pin.buildModelFromUrdf(str(panda))
    data = single.createData()
    rng = np.random.default_rng(2)
    q = rng.uniform(*robot.sample_range, (1, robot.n_joints))[0]
    from dlgjk_jax._src.robots.kinematics import robot_frames

    frames = np.asarray(robot_frames(robot, q))
    for side, y in (("left_", 0.3), ("right_", -0.3)):
        qs = np.zeros(single.nq)
        for j, name in enumerate(robot.joint_names):
            if name.startswith(side) and single.existJointName(name[len(side) :]):
                qs[single.idx_qs[single.getJointId(name[len(side) :])]] = q[j]
        finger = [single.idx_qs[single.getJointId(f"panda_finger_joint{k}")] for k in (1, 2)]
        qs[finger[1]] = qs[finger[0]]  # the second finger mimics the first
        pin.forwardKinematics(single, data, qs)
        pin.updateFramePlacements(single, data)
        for i, link in enumerate(robot.links):
            if link.name.startswith(side):
                ref = data.oMf[single.getFrameId(link.name[len(side) :])]
                np.testing.assert_allclose(frames[i, :3, 3], ref.translation + [0, y, 0],
                                           atol=1e-9)  # fmt: skip
                np.testing.assert_allclose(frames[i, :3, :3], ref.rotation, atol=1e-9)
