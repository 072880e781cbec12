"""OMPL planning problems checked by the package (OMPL >= 2, nanobind bindings).

The state space is a `RealVectorStateSpace` of the planned joints (default: all of
`robot.joint_names`), bounded by `robot.sample_range` (the robot's limits, [-pi, pi]
for continuous joints: a motion never wraps around, it stays inside the box). Joints
not planned are held at the start's values.

Two checkers (`checker=`):

- `"dlgjk"`: `DLGJKValidityChecker` (exact GJK, one compiled call per state) and
  `DLGJKMotionValidator`, which accepts a motion only if the whole straight motion is
  certified free (`checkers.MotionChecker`).
- `"discrete-reference"`: `ReferenceValidityChecker` over a judge of one state that
  the caller passes (`reference=`: anything with `.collides(q)` and `.name`, such as
  `dlgjk_jax.judges.reference_checker(robot)`, Pinocchio + coal on the URDF's
  original geometry, or coal on our hulls for a robot without URDF; the package
  itself never imports the judges) with OMPL's default `DiscreteMotionValidator`, which checks
  states along the motion every `getStateValidityCheckingResolution()` (0.01) of the
  space's maximum extent: what a plain OMPL setup does.

`lastValid`: OMPL's `checkMotion(s1, s2, lastValid)` overload cannot be implemented in
Python with OMPL 2's bindings: their `MotionValidator` trampoline forwards it to
`checkMotion(s1, s2)` and leaves `lastValid` as the planner initialised it (fraction
0). Planners that use it (KPIECE1, BKPIECE1, LBKPIECE1, ...) then keep no part of a
rejected motion: conservative, never a wrong "valid". `MotionChecker.last_valid`
gives the answer (the last certified-free parameter) outside OMPL.

Seeds: OMPL takes ONE seed per process (`ompl.util.RNG.setSeed` before its first
random number; later calls are ignored). `plan(seed=...)` sets it on the first call in
a process; a later call with another seed warns and runs on the process's sequence.
Run one process per seed for repeatable runs (`dlgjk bench plan` does).

Logging: OMPL logs its debug and info lines to stderr by default; importing this module
lowers that to warnings and errors (`ompl.util.setLogLevel(ompl.util.LOG_INFO)` after
the import brings them back).
"""

from __future__ import annotations

import time
import warnings
from typing import NamedTuple, Sequence

import numpy as np

from ..checking.exact import exact_check
from ..checking.limits import InvalidJointValueError, validate_q
from ..checking.motions import DEFAULT_RESOLUTION, check_resolution
from ..robots.types import Robot
from .checkers import DEFAULT_SCREEN, MotionChecker, StateChecker

try:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou
except ImportError as err:  # the optional extra
    raise ImportError(
        f"planning needs OMPL >= 2 ({err}): pip install 'dlgjk_jax[planning]'"
    ) from None

if ou.getLogLevel() in (ou.LOG_DEV2, ou.LOG_DEV1, ou.LOG_DEBUG, ou.LOG_INFO):  # the default: debug
    ou.setLogLevel(ou.LOG_WARN)

CHECKERS = ("dlgjk", "discrete-reference")
_process_seed: list = []  # the seed given to OMPL in this process, once


class JointMap:
    """Between OMPL states of the planned joints and (n_joints,) robot states."""

    def __init__(self, robot: Robot, joints: Sequence[int], fixed: np.ndarray):
        """Args:
        robot: the robot.
        joints: (d,) indices of the planned joints into `robot.joint_names`.
        fixed: (n_joints,) values of the joints not planned, SI units.
        """
        self.robot = robot
        self.joints = np.asarray(joints, int)
        self.fixed = np.asarray(fixed, np.float64)
        self.dim = len(self.joints)

    def q(self, state) -> np.ndarray:
        """(n_joints,) float64 robot state of an OMPL state, SI units."""
        q = self.fixed.copy()
        q[self.joints] = state[0 : self.dim]
        return q

    def set(self, state, q) -> None:
        """Write the planned joints of the (n_joints,) q into the OMPL state."""
        state[0 : self.dim] = [float(x) for x in np.asarray(q, np.float64)[self.joints]]


def _guarded(errors: list, fn, *args) -> bool:
    """fn(*args) as a bool; an exception is a "not valid" answer to OMPL, kept in
    `errors` for `plan` to raise afterwards (a failing checker never reads as "no path
    found", and never as "valid")."""
    try:
        return bool(fn(*args))
    except Exception as err:  # noqa: BLE001 - reported by plan()
        errors.append(f"{type(err).__name__}: {err}")
        return False


class DLGJKValidityChecker(ob.StateValidityChecker):
    """OMPL state validity by exact GJK (`checkers.StateChecker`)."""

    def __init__(self, si, joint_map: JointMap, states: StateChecker):
        super().__init__(si)
        self.joint_map, self.states = joint_map, states
        self.calls, self.errors = 0, []

    def isValid(self, state) -> bool:  # noqa: N802 - OMPL's name
        self.calls += 1
        return _guarded(self.errors, lambda s: self.states.free(self.joint_map.q(s)), state)


class DLGJKMotionValidator(ob.MotionValidator):
    """OMPL motion validity, certified (`checkers.MotionChecker`): True only if the
    whole straight motion s1 -> s2 is certified free."""

    def __init__(self, si, joint_map: JointMap, motions: MotionChecker):
        super().__init__(si)
        self.joint_map, self.motions = joint_map, motions
        self.calls, self.valid, self.errors = 0, 0, []

    def checkMotion(self, s1, s2) -> bool:  # noqa: N802 - OMPL's name
        self.calls += 1
        jm = self.joint_map
        ok = _guarded(self.errors, lambda a, b: self.motions.free(jm.q(a), jm.q(b)), s1, s2)
        self.valid += ok
        return ok


class ReferenceValidityChecker(ob.StateValidityChecker):
    """OMPL state validity by a reference judge (`reference.collides(q)`)."""

    def __init__(self, si, joint_map: JointMap, reference):
        super().__init__(si)
        self.joint_map, self.reference = joint_map, reference
        self.calls, self.errors = 0, []

    def isValid(self, state) -> bool:  # noqa: N802 - OMPL's name
        self.calls += 1
        return _guarded(
            self.errors, lambda s: not self.reference.collides(self.joint_map.q(s)), state
        )


class Problem(NamedTuple):
    """An OMPL problem and the Python objects it needs alive."""

    setup: "og.SimpleSetup"
    """The SimpleSetup: space, checkers, start and goal."""
    space_information: "ob.SpaceInformation"
    joint_map: JointMap
    validity: ob.StateValidityChecker
    """The state validity checker (counts `calls`)."""
    motion: DLGJKMotionValidator | None
    """Our motion validator, or None (OMPL's DiscreteMotionValidator)."""
    checker: str


def _joint_indices(robot: Robot, joints) -> np.ndarray:
    if joints is None:
        return np.arange(robot.n_joints)
    out = [robot.joint_names.index(j) if isinstance(j, str) else int(j) for j in joints]
    if len(set(out)) != len(out) or not all(0 <= j < robot.n_joints for j in out):
        raise ValueError(f"joints must be distinct joints of {robot.name!r}, got {joints!r}")
    return np.asarray(out)


def _end_state(robot: Robot, q, what: str) -> np.ndarray:
    """(n_joints,) float64 `q`, continuous joints wrapped; refuses a wrong shape or type
    and NaN, infinite or out-of-limit values (OMPL would search for the whole time
    limit), naming `what` (start, goal) and the joint."""
    try:
        arr = np.asarray(q)
        shape = arr.shape
    except (TypeError, ValueError):
        shape = "ragged"
    if shape != (robot.n_joints,):
        raise ValueError(f"{what} must have shape ({robot.n_joints},), got {shape}")
    try:
        return validate_q(robot, arr).astype(np.float64)
    except InvalidJointValueError as err:
        raise ValueError(f"{what}: {err.describe()}") from None
    except ValueError as err:  # not real numbers
        raise ValueError(f"{what}: {err}") from None


def _require_free(robot: Robot, q: np.ndarray, what: str, collides: bool, judge: str) -> None:
    """Refuse a colliding start or goal (OMPL would only warn and find no path),
    naming it, the checker that judged it, and the arm pairs exact GJK finds in
    contact."""
    if not collides:
        return

    hits = np.asarray(exact_check(robot, q[None].astype(np.float32)).pair_collision)[0]
    pairs = ", ".join("-".join(p) for p, hit in zip(robot.pairs, hits, strict=True) if hit)
    where = f"arm pair(s) {pairs} in contact" if pairs else "no arm pair in contact for exact GJK"
    by = "exact GJK" if judge == "exact GJK" else f"the reference, {judge}"
    raise ValueError(f"{what} collides ({by}): {where}; a plan needs a free start and goal")


def planner_names() -> list[str]:
    """The planners `plan` takes: the `ompl.geometric` planner classes of this OMPL."""
    return sorted(
        name
        for name in dir(og)
        if isinstance(getattr(og, name), type) and issubclass(getattr(og, name), ob.Planner)
    )


def make_problem(
    robot: Robot,
    start,
    goal,
    *,
    checker: str = "dlgjk",
    joints: Sequence[str | int] | None = None,
    resolution: float = DEFAULT_RESOLUTION,
    screen: int = DEFAULT_SCREEN,
    states: StateChecker | None = None,
    reference=None,
) -> Problem:
    """An OMPL SimpleSetup from `start` to `goal`, checked by `checker`.

    Args:
      robot: the robot.
      start: (n_joints,) start state, SI units.
      goal: (n_joints,) goal state, SI units; joints not planned must equal start's.
      checker: `"dlgjk"` or `"discrete-reference"` (module docstring).
      joints: the planned joints (names or indices; default all).
      resolution: `"dlgjk"`: the certificate's smallest sub-motion, m or rad.
      screen: `"dlgjk"`: interior states checked before certifying a motion.
      states: `"dlgjk"`: a `StateChecker` of `robot` to reuse (its compilation).
      reference: `"discrete-reference"`: the judge of one state (required; e.g.
        `dlgjk_jax.judges.reference_checker(robot)`).

    Returns:
      `Problem` (call `.setup.solve`, or use `plan`).

    Raises:
      ValueError: an unknown checker, bad joints, a start or goal of the wrong shape,
        with a NaN, infinite or out-of-limit value, or colliding (for `checker`;
        naming the arm pairs), goal and start differing in joints not planned, a
        resolution that is not a finite number > 0, a screen that is not an integer
        >= 0.
    """
    if checker not in CHECKERS:
        raise ValueError(f"checker must be one of {CHECKERS}, got {checker!r}")
    check_resolution(resolution)
    if isinstance(screen, bool) or not isinstance(screen, (int, np.integer)) or screen < 0:
        raise ValueError(f"screen must be an integer >= 0, got {screen!r}")
    idx = _joint_indices(robot, joints)
    q0, q1 = _end_state(robot, start, "start"), _end_state(robot, goal, "goal")
    held = np.setdiff1d(np.arange(robot.n_joints), idx)
    if not np.array_equal(q0[held], q1[held]):
        raise ValueError("start and goal differ in joints that are not planned")
    lower, upper = robot.sample_range
    space = ob.RealVectorStateSpace()
    for j in idx:
        space.addDimension(robot.joint_names[j], float(lower[j]), float(upper[j]))
    si = ob.SpaceInformation(space)
    jm = JointMap(robot, idx, q0)
    motion = None
    if checker == "dlgjk":
        states = states if states is not None else StateChecker(robot)
        for what, q in (("start", q0), ("goal", q1)):
            _require_free(robot, q, what, not states.free(q), "exact GJK")
        validity = DLGJKValidityChecker(si, jm, states)
        motion = DLGJKMotionValidator(
            si, jm, MotionChecker(robot, states, resolution=resolution, screen=screen)
        )
        si.setStateValidityChecker(validity)
        si.setMotionValidator(motion)
    else:
        if reference is None:
            raise ValueError(
                "checker='discrete-reference' needs reference=: a judge of one state, "
                "e.g. dlgjk_jax.judges.reference_checker(robot)"
            )
        name = getattr(reference, "name", type(reference).__name__)
        for what, q in (("start", q0), ("goal", q1)):
            _require_free(robot, q, what, reference.collides(q), name)
        validity = ReferenceValidityChecker(si, jm, reference)
        si.setStateValidityChecker(validity)
    si.setup()
    setup = og.SimpleSetup(si)
    s, g = si.allocState(), si.allocState()
    jm.set(s, q0)
    jm.set(g, q1)
    setup.setStartAndGoalStates(s, g)
    return Problem(setup, si, jm, validity, motion, checker)


class PlanResult(NamedTuple):
    solved: bool
    """An exact solution was found within the time limit."""
    path: np.ndarray | None
    """(T, n_joints) the solution's states, SI units (None if not solved)."""
    time_s: float
    """Seconds in the planner's solve (setup and compilation excluded)."""
    state_checks: int
    """State validity calls (for the reference: those of its motion checks too)."""
    motion_checks: int
    """Motion validity calls."""
    valid_motions: int
    """Motions found valid."""
    status: str
    """OMPL's planner status."""


def seed_ompl(seed: int | None) -> None:
    """Seed OMPL's process-wide RNG (`ompl.util.RNG.setSeed`) once per process.

    Raises a warning, and leaves the seed, if a different seed was set before in this
    process (OMPL ignores later seeds)."""
    if seed is None:
        return
    if not _process_seed:
        if seed <= 0:
            raise ValueError(f"OMPL seeds must be positive integers, got {seed}")
        ou.RNG.setSeed(int(seed))
        _process_seed.append(int(seed))
    elif _process_seed[0] != seed:
        warnings.warn(
            f"OMPL takes one seed per process: seed {seed} ignored, the process runs on "
            f"seed {_process_seed[0]}'s sequence (use one process per seed)",
            stacklevel=3,
        )


def plan(
    robot: Robot,
    start,
    goal,
    *,
    planner: str = "RRTConnect",
    seed: int | None = None,
    time_limit: float = 10.0,
    checker: str = "dlgjk",
    simplify: bool = False,
    problem: Problem | None = None,
    **problem_options,
) -> PlanResult:
    """Plan from `start` to `goal` with an OMPL geometric planner.

    Args:
      robot: the robot.
      start: (n_joints,) start state, SI units.
      goal: (n_joints,) goal state, SI units.
      planner: a planner class of `ompl.geometric` (`planner_names()`: `"RRTConnect"`,
        `"RRT"`, `"PRM"`, `"BITstar"`, ... as the installed OMPL's bindings have them).
      seed: OMPL's seed (see `seed_ompl`: once per process).
      time_limit: seconds the planner may run, a finite number > 0.
      checker: `"dlgjk"` or `"discrete-reference"` (see `make_problem`).
      simplify: shortcut and smooth the solution (OMPL's path simplifier, checked by
        the same checkers; its time is not in `time_s`).
      problem: a `Problem` from `make_problem` to solve instead of a new one.
      **problem_options: passed to `make_problem` (`joints`, `states`, ...).

    Returns:
      `PlanResult`.

    Raises:
      ValueError: an unknown planner (the message lists them), a bad time limit, or
        what `make_problem` refuses (a bad, out-of-limit or colliding start or goal,
        naming which).
      RuntimeError: a checker raised during planning (its answers were "not valid").
    """
    names = planner_names()
    if planner not in names:
        raise ValueError(
            f"planner {planner!r} is not an ompl.geometric planner of this OMPL; it has "
            f"{', '.join(names)}"
        )
    cls = getattr(og, planner)
    number = isinstance(time_limit, (int, float, np.integer, np.floating))
    number = number and not isinstance(time_limit, bool)
    seconds = float(time_limit) if number else float("nan")
    if not 0 < seconds < float("inf"):
        raise ValueError(f"time_limit must be a finite number of seconds > 0, got {time_limit!r}")
    seed_ompl(seed)
    if problem is None:
        problem = make_problem(robot, start, goal, checker=checker, **problem_options)
    setup, si = problem.setup, problem.space_information
    setup.setPlanner(cls(si))
    t0 = time.perf_counter()
    status = setup.solve(seconds)
    elapsed = time.perf_counter() - t0
    solved = bool(setup.haveExactSolutionPath())
    if solved and simplify:
        setup.simplifySolution()
    errors = problem.validity.errors + (problem.motion.errors if problem.motion else [])
    if errors:
        raise RuntimeError(f"a checker failed during planning ({len(errors)}x): {errors[0]}")
    path = None
    if solved:
        sol = setup.getSolutionPath()
        path = np.stack([problem.joint_map.q(sol.getState(i)) for i in range(sol.getStateCount())])
    if problem.motion is not None:
        motions, valid = problem.motion.calls, problem.motion.valid
    else:
        mv = si.getMotionValidator()
        motions, valid = mv.getCheckedMotionCount(), mv.getValidMotionCount()
    return PlanResult(
        solved, path, elapsed, problem.validity.calls, motions, valid, status.asString()
    )
