"""Every example robot by name, judged by Pinocchio + coal on the URDF's original
collision geometry (boxes, cylinders, spheres, triangle meshes as Pinocchio builds
them), not on our hulls.

Our hulls contain the original shapes, so every state in which the original geometry
of two arms collides must be "collision" for us: on uniform states, and on states
bisected (by the judge) to within a few tenths of a millimetre of contact.
Needs the `robots` extra; skipped without it.
"""

import json
import warnings

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="Pinocchio and example-robot-data are in the 'test' extra")

import dlgjk_jax  # noqa: E402
from dlgjk_jax.robots import examples  # noqa: E402
from dlgjk_jax.testing import PinocchioReference  # noqa: E402
from dlgjk_jax.tools import cli  # noqa: E402

from .test_cli import run_cli  # noqa: E402
from .test_false_free import _path_file  # noqa: E402

pytestmark = pytest.mark.slow

try:
    examples.example_robot_share()
except ImportError as err:
    pytest.skip(str(err), allow_module_level=True)

UNIFORM = 3000  # judged uniform states (our check sees the first CHECKED of them)
CHECKED = 600
NEAR = 120  # segments bisected towards contact
BISECTIONS = 14


def near_contact(ref, q_free, q_hit, steps: int = BISECTIONS):
    """(colliding side, free side), each (n, n_joints): the judge's own contact
    bracketed along each segment from a free to a colliding state."""
    lo, hi = q_free.copy(), q_hit.copy()
    for _ in range(steps):
        mid = (lo + hi) / 2
        hit = ref.collisions(mid).any(1)
        hi = np.where(hit[:, None], mid, hi)
        lo = np.where(hit[:, None], lo, mid)
    return hi, lo


@pytest.mark.parametrize("name", sorted(examples.EXAMPLE_ROBOTS))
def test_example_robot_never_calls_a_colliding_state_free(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the arms cover the hands: nothing unclaimed
        robot = examples.example_robot(name)
    ref = PinocchioReference(robot, geometry="original")
    rng = np.random.default_rng(0)
    q = rng.uniform(*robot.sample_range, (UNIFORM, robot.n_joints))
    hit = ref.collisions(q).any(1)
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
    for name in examples.EXAMPLE_ROBOTS:
        assert cli.main(["robot", "--robot", f"example:{name}", "--json"]) == 0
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
    hit = ref.collisions(q).any(1)
    q = np.concatenate([q[hit][:20], q[~hit][:20]])
    csv = _path_file(tmp_path / "talos.csv", robot, q)
    rc, out, _ = run_cli(["check", str(csv), *talos, "--json"])
    res = json.loads(out)
    assert res["checker"] == "exact" and rc == (3 if hit.any() else 0)
    ours = np.array(res["collision"], bool)
    assert not (ref.collisions(q).any(1) & ~ours).any()  # no false "free"
    runs = {
        "robot": ["robot"],
        "figure": ["figure", "--out", str(tmp_path / "talos.png")],
        # sizes in one padded batch size (1,024), so the commands share compiled kernels
        "dataset": ["dataset", "--samples", "1000", "--out", str(tmp_path)],
        "bench urdf": ["bench", "urdf", "--states", "1000", "--json"],
        "bench gjk": ["bench", "gjk", "--queries", "500", "--states", "1000"],  # text output
    }
    for name, args in runs.items():
        rc, out, err = run_cli([*args, *talos])
        assert rc == 0 and out, (name, err)
    sizes = ["--train-states", "1000", "--calibrate-states", "1000", "--holdout-states", "1000"]
    rc, out, err = run_cli(["train", *sizes, "--epochs", "1", "--out-dir", str(tmp_path), *talos])
    model = tmp_path / "talos_left-right.dlnet"
    assert (rc, model.is_file()) in ((0, True), (3, False)), err  # written only if it passed
    for args in (["demo"], ["verify"], ["bench", "paper"], ["bench", "guard"], ["bench", "dlnet"]):
        rc, _, err = run_cli([*args, *talos])
        assert rc == 2 and err.count("\n") == 1 and "'talos'" in err, (args, err)


@pytest.mark.parametrize("name", sorted(examples.EXAMPLE_ROBOTS))
def test_arms_hold_every_collision_element_their_own_joints_move(name):
    """Coverage judged by Pinocchio's tree, not by our unclaimed-link rule: every
    original collision element moved by a joint that moves one arm's colliders and no
    other arm's lies on a link of that arm."""
    robot = examples.example_robot(name)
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
