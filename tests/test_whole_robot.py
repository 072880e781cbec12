"""The whole robot by default: every link pair that can move apart, judged by Pinocchio +
coal in float64 on the URDF's original geometry, with the pairs chosen by Pinocchio's
own joint tree (elements on different joints that are not parent and child) minus the
robot's SRDF (`PinocchioReference(geometry="whole")`): not by our pair rule.

Baxter and Talos use their shipped SRDFs. TIAGo dual ships none and, without one,
collides in every state (hand meshes that overlap at their joints); it is checked with
the SRDF that `dlgjk robot` prints for its always-colliding pairs, the workflow the
docs give.
"""

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio", reason="Pinocchio is in the 'test' extra")

import dlgjk_jax  # noqa: E402
from dlgjk_jax._src.robots import examples  # noqa: E402
from dlgjk_jax._src.robots.robot_data import example_robots_folder  # noqa: E402
from dlgjk_jax._src.robots.types import BODY_GROUP  # noqa: E402
from dlgjk_jax.judges import PinocchioReference  # noqa: E402

from .helpers import survey_srdf  # noqa: E402

try:
    example_robots_folder()
except ImportError as err:
    pytest.skip(str(err), allow_module_level=True)

CONTACT_RAD = 1e-4
"""Bisection stops when the segment's largest joint step is below this (radians)."""


def _shipped_srdf(name):
    return examples.example_srdf(name)


@pytest.fixture(scope="module", params=["baxter", "talos", "tiago_dual"])
def whole(request, tmp_path_factory):
    """(robot, judge): the robot as loaded by default, and the independent judge."""
    name = request.param
    srdf = _shipped_srdf(name) or survey_srdf(name, tmp_path_factory.mktemp(name))
    robot = dlgjk_jax.load_robot(f"example:{name}", srdf=srdf)
    return robot, PinocchioReference(robot, geometry="whole", srdf=srdf)


def _judge_links(judge):
    """The link-name pairs of the judge's element pairs."""
    model, objects = judge.model, judge.geometry.geometryObjects
    return {
        frozenset((model.frames[objects[p.first].parentFrame].name,
                   model.frames[objects[p.second].parentFrame].name))
        for p in judge.geometry.collisionPairs
    }  # fmt: skip


def _our_links(robot):
    return {
        frozenset(robot.links[robot.colliders[k].link].name for k in ij)
        for a, b in robot.pairs
        for ij in robot.collider_pairs(a, b)
    }


@pytest.mark.slow
def test_the_checked_link_pairs_are_pinocchios(whole):
    """Our rule (not one rigid body, not joined by one joint, not in the SRDF) picks
    exactly the link pairs Pinocchio's joint tree picks, and the body group is there."""
    robot, judge = whole
    assert _our_links(robot) == _judge_links(judge)
    assert BODY_GROUP in robot.arm_names and (robot.arm_names[0], BODY_GROUP) in robot.pairs


def _bisect(judge, free, hit):
    """(free, colliding) states by the judge within `CONTACT_RAD` of each other on the
    segment from `free` to `hit`."""
    while np.abs(hit - free).max() > CONTACT_RAD:
        mid = 0.5 * (free + hit)
        if judge.collides_any(mid[None])[0]:
            hit = mid
        else:
            free = mid
    return free, hit


def _near_contact(judge, q, hit, segments, rng):
    """(2 * segments, n_joints) states: both ends of bisections to contact between
    judged-free and judged-colliding states of `q`."""
    free, colliding = q[~hit], q[hit]
    out = []
    for _ in range(segments):
        a, b = free[rng.integers(len(free))], colliding[rng.integers(len(colliding))]
        out.extend(_bisect(judge, a, b))
    return np.array(out)


@pytest.mark.slow
def test_no_state_the_judge_finds_colliding_is_called_free(whole):
    """Uniform states, and states bisected to within 1e-4 rad of contact: 0 false
    "free" by the whole-robot judge; the false-alarm rate is printed."""
    robot, judge = whole
    rng = np.random.default_rng(7)
    lower, upper = robot.sample_range
    q = rng.uniform(lower, upper, (300, robot.n_joints))
    hit = judge.collides_any(q)
    assert 0 < hit.sum() < len(q), "both verdicts occur"
    near = _near_contact(judge, q, hit, 12 if robot.name == "tiago_dual" else 30, rng)
    q_all = np.concatenate([q, near])
    judged = np.concatenate([hit, judge.collides_any(near)])
    ours = np.asarray(dlgjk_jax.exact_check(robot, q_all.astype(np.float32)).collision)
    false_free = np.flatnonzero(judged & ~ours)
    assert false_free.size == 0, f"{robot.name}: false 'free' at states {false_free[:10]}"
    alarms = (~judged & ours).sum() / max((~judged).sum(), 1)
    print(f"{robot.name}: {len(q_all)} states, false alarms {alarms:.1%} of the free ones")


@pytest.mark.slow
def test_a_baxter_arm_inside_its_torso_or_head_is_a_collision():
    """A state where a Baxter arm reaches into the torso or the head, and nothing else
    collides: the arm-only check calls it free, the default whole robot a collision.
    Built by bisection against the judge, to within 1e-4 rad of contact."""
    srdf = _shipped_srdf("baxter")
    robot = dlgjk_jax.load_robot("example:baxter")
    judge = PinocchioReference(robot, geometry="whole", srdf=srdf)
    arms_only = dlgjk_jax.load_robot("example:baxter", pairs="arms")
    arms_judge = PinocchioReference(arms_only, geometry="original")
    body = {robot.links[c.link].name for c in robot.colliders if c.arm == BODY_GROUP}
    assert {"torso", "head"} <= body or {"collision_head_link_1", "torso"} <= body
    rng = np.random.default_rng(3)
    lower, upper = robot.sample_range
    q = rng.uniform(lower, upper, (500, robot.n_joints))
    hit = judge.collides_any(q)
    free = q[~hit][0]
    found = 0
    for target in q[hit][:200]:
        _, inside = _bisect(judge, free, target)  # just past the first contact
        arm_q = _arm_joints(arms_only, robot, inside)
        if arms_judge.distances(arm_q).min() < 0.02:
            continue  # the first contact is arm against arm: not the case sought
        assert dlgjk_jax.exact_check(robot, inside.astype(np.float32)).collision
        assert not dlgjk_jax.exact_check(arms_only, arm_q[0].astype(np.float32)).collision
        found += 1
        if found == 3:
            break
    assert found == 3, "no arm-into-body contact in 200 bisections"


def _arm_joints(arms_only, robot, q):
    """(1, arms_only.n_joints) of the whole robot's (n_joints,) state `q`."""
    index = [robot.joint_names.index(n) for n in arms_only.joint_names]
    return np.asarray(q)[index][None]
