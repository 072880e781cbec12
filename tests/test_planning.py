"""OMPL planning checked by the package (`dlgjk_jax.planning`), judged by references
independent of our GJK: coal on our hulls posed by float64 kinematics (four_arm, no
URDF) and Pinocchio + coal on Baxter's ORIGINAL URDF geometry."""

import numpy as np
import pytest

pytest.importorskip("ompl", reason="OMPL is in the 'planning' and 'test' extras")

from dlgjk_jax._src.checking.paths import check_path  # noqa: E402
from dlgjk_jax._src.robots.io import load_robot  # noqa: E402
from dlgjk_jax.judges import reference_checker  # noqa: E402
from dlgjk_jax.planning import (  # noqa: E402
    MotionChecker,
    StateChecker,
    make_problem,
    plan,
)

DENSE_STEP = 2e-3  # rad or m between the reference's samples of a motion


@pytest.fixture(scope="module")
def four_arm():
    robot = load_robot("four_arm")
    return robot, StateChecker(robot), reference_checker(robot)


@pytest.fixture(scope="module")
def baxter():
    pytest.importorskip("pinocchio", reason="Pinocchio is in the 'test' extra")
    try:
        robot = load_robot("example:baxter")
    except ImportError as err:
        pytest.skip(str(err))
    return robot, StateChecker(robot), reference_checker(robot)


def dense(q0, q1, step=DENSE_STEP) -> np.ndarray:
    """(S, n) states on the straight motion q0 -> q1, ends included."""
    n = int(np.ceil(np.max(np.abs(q1 - q0)) / step)) + 1
    return q0 + np.linspace(0, 1, max(n, 2))[:, None] * (q1 - q0)


def free_state(robot, states, reference, rng) -> np.ndarray:
    while True:
        q = rng.uniform(*robot.sample_range)
        if states.free(q) and not reference.collides(q):
            return q


def colliding_motion(robot, states, reference, seed=0):
    """(q0, q1): both ends free for both checkers, the reference finds a colliding
    state between them at dense samples."""
    rng = np.random.default_rng(seed)
    while True:
        a = free_state(robot, states, reference, rng)
        b = free_state(robot, states, reference, rng)
        if any(reference.collides(q) for q in dense(a, b, 10 * DENSE_STEP)[1:-1]):
            return a, b


def validity_agrees_with_reference(robot, states, reference, n=200, seed=0) -> int:
    rng = np.random.default_rng(seed)
    qs = rng.uniform(*robot.sample_range, (n, robot.n_joints))
    hits = np.array([reference.collides(q) for q in qs])
    ours = np.array([states.free(q) for q in qs])
    assert not np.any(ours & hits), (
        f"free where the reference collides: {np.flatnonzero(ours & hits)}"
    )
    return int(hits.sum())


def test_state_checker_never_free_where_coal_collides(four_arm):
    assert validity_agrees_with_reference(*four_arm) > 0  # the test can fail


@pytest.mark.slow
def test_state_checker_never_free_where_baxter_original_geometry_collides(baxter):
    assert validity_agrees_with_reference(*baxter) > 0


@pytest.mark.parametrize(
    "bad",
    [np.nan, np.inf, -np.inf, 10.0],  # 10 m/rad: out of every limit
)
def test_invalid_states_are_never_valid(four_arm, bad):
    robot, states, _ = four_arm
    q = np.asarray(robot.sample_range[0] + robot.sample_range[1], float) / 2
    q[5] = bad
    assert not states.free(q)
    assert not states.free(q[:-1])  # wrong shape
    assert not states.free(np.array(["a"] * robot.n_joints))
    motions = MotionChecker(robot, states)
    assert not motions.free(q, np.asarray(robot.sample_range[0], float))
    # and through OMPL: the problem's SpaceInformation asks our checker
    home = (robot.sample_range[0] + robot.sample_range[1]) / 2
    problem = make_problem(robot, home, home, states=states)
    si, jm = problem.space_information, problem.joint_map
    state = si.allocState()
    jm.set(state, q)
    assert not si.isValid(state)
    good = si.allocState()
    jm.set(good, home)
    assert not si.checkMotion(good, state)


def certified_motions_hold(robot, states, reference, seed=0):
    """A motion with free ends and a colliding middle is rejected (with and without
    the screen); short pieces the validator accepts are free at dense samples."""
    a, b = colliding_motion(robot, states, reference, seed)
    for screen in (0, 3):
        assert not MotionChecker(robot, states, screen=screen).free(a, b)
    problem = make_problem(robot, a, b, states=states)
    si, jm = problem.space_information, problem.joint_map
    s1, s2 = si.allocState(), si.allocState()
    jm.set(s1, a)
    jm.set(s2, b)
    assert not si.checkMotion(s1, s2)
    motions = MotionChecker(robot, states, screen=0)
    accepted = 0
    for frac in (0.02, 0.05, 0.1, 0.2):
        end = a + frac * (b - a)
        if motions.free(a, end):
            accepted += 1
            assert not any(reference.collides(q) for q in dense(a, end)), frac
    assert accepted > 0  # something was certified, so the check above ran
    t = motions.last_valid(a, b)
    assert 0 <= t < 1
    assert not any(reference.collides(q) for q in dense(a, a + t * (b - a)))


@pytest.mark.slow  # compiles the certificate's exact_check sizes (about 10 s)
def test_motion_validator_rejects_a_motion_colliding_between_free_ends(four_arm):
    certified_motions_hold(*four_arm)


@pytest.mark.slow
def test_motion_validator_on_baxter_original_geometry(baxter):
    certified_motions_hold(*baxter)


@pytest.mark.slow
def test_rrtconnect_path_on_four_arm_is_certified_and_free_for_coal(four_arm):
    robot, states, reference = four_arm
    a, b = colliding_motion(robot, states, reference, seed=1)
    res = plan(robot, a, b, seed=7, time_limit=60.0, states=states)
    assert res.solved and res.status == "Exact solution"
    assert res.state_checks > 0 and res.motion_checks >= len(res.path) - 1
    np.testing.assert_allclose(res.path[0], a)
    np.testing.assert_allclose(res.path[-1], b)
    cp = check_path(robot, res.path, segments=True)
    assert cp.segment_certified.all() and not cp.collision.any()
    for q0, q1 in zip(res.path[:-1], res.path[1:], strict=True):
        assert not any(reference.collides(q) for q in dense(q0, q1, 5e-3))


def test_a_checker_that_raises_fails_the_plan(four_arm, monkeypatch):
    robot, states, reference = four_arm
    a, b = colliding_motion(robot, states, reference)
    problem = make_problem(robot, a, b, states=states)

    def broken(q):
        raise FloatingPointError("broken checker")

    monkeypatch.setattr(problem.validity.states, "free", broken)
    with pytest.raises(RuntimeError, match="broken checker"):
        plan(robot, a, b, time_limit=1.0, problem=problem)


def test_bad_problems_raise(four_arm):
    robot, states, _ = four_arm
    home = (robot.sample_range[0] + robot.sample_range[1]) / 2
    with pytest.raises(ValueError, match="checker"):
        make_problem(robot, home, home, checker="sampled")
    with pytest.raises(ValueError, match="shape"):
        make_problem(robot, home[:3], home, states=states)
    moved = home.copy()
    moved[0] += 0.1
    with pytest.raises(ValueError, match="not planned"):
        make_problem(robot, home, moved, joints=list(range(1, robot.n_joints)), states=states)
    with pytest.raises(ValueError, match="planner"):
        plan(robot, home, home, planner="NoSuchPlanner", states=states)
