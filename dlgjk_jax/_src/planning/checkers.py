"""The planner's two questions, answered by the package: is this state free, is this
motion free (no OMPL here; `ompl_problem` wraps these for OMPL).

`StateChecker` answers one state per call with exact GJK (every checked collider pair,
the sphere-and-capsule broadphase, `exact_check`'s verdict rule), compiled once for
one (n_joints,) float32 state: the guard's exact kernel (`learning.guard.guard_exact`)
with every arm pair at risk, so a call is one dispatch, no padding to a batch.

`MotionChecker` answers one straight joint-space motion q0 -> q1 per call, CERTIFIED:
True only if every point of the motion is certified free (`check_motions`' motion
bound and bisection, see `checking.motions`), not sampled at a resolution. Before
certifying, a few interior states are checked with the `StateChecker` (`screen` of
them): a colliding one proves the motion not free, so it
is rejected at the cost of a few single-state calls. Rejecting is always safe; only
acceptance needs the certificate.

Invalid input (NaN, infinite, out-of-limit values, a wrong shape) is never free: the
checkers answer False.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..checking.limits import invalid_values, wrap_continuous
from ..checking.motions import DEFAULT_RESOLUTION, check_motions
from ..learning.guard import guard_exact
from ..robots.types import Robot, joint_dtype

DEFAULT_SCREEN = 3
"""Interior states a `MotionChecker` checks before certifying (at t = k / (screen + 1))."""


def _as_state(robot: Robot, q) -> np.ndarray | None:
    """(n_joints,) float64 q, continuous joints wrapped; None if q is not one valid
    state (wrong shape or dtype, NaN, infinite, out of `checked_limits`)."""
    try:
        arr = np.asarray(q)
        arr = arr.astype(joint_dtype(arr.dtype), copy=False).astype(np.float64)
    except (TypeError, ValueError):
        return None
    if arr.shape != (robot.n_joints,):
        return None
    arr = wrap_continuous(robot, arr)
    return None if invalid_values(robot, arr).any() else arr


class StateChecker:
    """Exact self-collision verdict of one state per call (compiled once)."""

    def __init__(self, robot: Robot):
        """Args:
        robot: the robot; every arm pair of `robot.pairs` is checked.
        """
        self.robot = robot
        self.calls = 0
        """States checked so far."""
        kernel = functools.partial(guard_exact, robot, robot.pairs)
        example = (jnp.zeros(robot.n_joints, jnp.float32), jnp.ones(len(robot.pairs), bool))
        self._kernel = jax.jit(kernel).lower(*example).compile()
        self._all_pairs = jax.device_put(example[1])
        self._kernel(example[0], self._all_pairs)  # warm-up

    def free(self, q) -> bool:
        """True only if the (n_joints,) state q (SI units) is valid and collision-free."""
        self.calls += 1
        arr = _as_state(self.robot, q)
        if arr is None:
            return False
        return not bool(self._kernel(arr.astype(np.float32), self._all_pairs))


def certified_motion(
    robot: Robot, q0: np.ndarray, q1: np.ndarray, resolution: float
) -> tuple[bool, float]:
    """Certificate of the straight motion q0 -> q1 ((n_joints,) each, SI units, as
    given: continuous joints not wrapped between them; `checking.motions.check_motions`).

    Returns:
      (free, last_valid): free is True only if the whole motion, ends included, is
      certified free; last_valid is the parameter t in [0, 1] up to which the motion
      is certified free (1 if free; the start of the first uncertified interval
      otherwise; -1 if the start itself is not free).
    """
    res = check_motions(robot, q0[None], q1[None], resolution=resolution, on_invalid="collision")
    if res.certified[0]:
        return True, 1.0
    if res.collision[0, 0] or not res.uncertified:
        return False, -1.0
    return False, float(res.uncertified[0][1])


class MotionChecker:
    """Certified verdict of one straight joint-space motion per call."""

    def __init__(
        self,
        robot: Robot,
        states: StateChecker | None = None,
        *,
        resolution: float = DEFAULT_RESOLUTION,
        screen: int = DEFAULT_SCREEN,
    ):
        """Args:
        robot: the robot.
        states: the `StateChecker` of the screen (default: a new one).
        resolution: smallest sub-motion (max joint change, m or rad) the bisection
          splits further (`check_motions`' `resolution`).
        screen: interior states checked first; 0 certifies every motion directly.
        """
        self.robot = robot
        self.states = states if states is not None else StateChecker(robot)
        self.resolution = resolution
        self.screen = screen
        self.calls = 0
        """Motions checked so far."""
        self.screened_out = 0
        """Motions rejected by a colliding interior state (no certificate run)."""
        self.certified = 0
        """Motions accepted (certified free)."""

    def free(self, q0, q1) -> bool:
        """True only if the straight motion q0 -> q1 ((n_joints,) each, SI units) is
        certified free, its end states included."""
        self.calls += 1
        a, b = (np.asarray(x, np.float64) for x in (q0, q1))
        if any(_as_state(self.robot, x) is None for x in (a, b)):
            return False
        for t in np.arange(1, self.screen + 1) / (self.screen + 1):
            if not self.states.free(a + t * (b - a)):
                self.screened_out += 1
                return False
        ok, _ = certified_motion(self.robot, a, b, self.resolution)
        self.certified += ok
        return ok

    def last_valid(self, q0, q1) -> float:
        """The parameter t in [0, 1] up to which the straight motion q0 -> q1 is
        certified free (1: all of it; -1: not even its start), what OMPL's
        `checkMotion(s1, s2, lastValid)` asks (its Python bindings cannot)."""
        a, b = (np.asarray(x, np.float64) for x in (q0, q1))
        if _as_state(self.robot, b) is None:  # only the start can be certified
            return 0.0 if self.states.free(a) else -1.0
        return certified_motion(self.robot, a, b, self.resolution)[1]
