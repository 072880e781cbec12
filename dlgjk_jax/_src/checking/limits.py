"""Joint values at the API: the one place where q is checked and normalised.

`validate_q` is the entry of every checker (`exact_check`, `DLGJK`, `Guard`,
`check_path`, `check_statistical`, `repair_path`): it wraps continuous joints into
[-pi, pi] in float64 (`wrap_continuous`) and checks shape, finiteness and
`checked_limits`. `within_limits` is the same rule traced inside jit, and
`invalid_values` the same rule on the host for one command (the guard's path).
Its refusal is an `InvalidJointValueError` (a `ValueError`) that carries the state,
joint, value and limits, so that a face can phrase it in its own terms (`dlgjk check`
names the file's line and `--on-invalid collision`; `plan` names the start or goal).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..robots.types import Robot, joint_dtype

LIMIT_TOLERANCE = 1e-7
"""Joint values this far (m or rad) outside a limit still count as inside: rounding of
values written as text or in float32 (float32(pi / 2) - pi / 2 = 4.4e-8). The
certified margin of grid models covers the reach beyond the grid this allows
(`threshold.coordinate_rounding_bound`).
Limits are first rounded to the dtype of the joint values, so the float32 rounding of
a limit (e.g. float32(pi / 2) > pi / 2) is inside."""


@functools.lru_cache(maxsize=None)
def checked_limits(robot: Robot, dtype) -> tuple[np.ndarray, np.ndarray]:
    """The range every joint value must lie in: the one limit rule of the package.

    The robot's limits, with [-pi, pi] for continuous joints (`validate_q` wraps them
    into it), rounded to `dtype` and widened by `LIMIT_TOLERANCE` in that dtype.

    Returns:
      (lower, upper), each (n_joints,) of `dtype`, metres or radians (read-only).
    """
    dtype = np.dtype(dtype)
    lower, upper = robot.sample_range
    tol = dtype.type(LIMIT_TOLERANCE)
    out = (lower.astype(dtype) - tol, upper.astype(dtype) + tol)
    for a in out:
        a.flags.writeable = False
    return out


def within_limits(robot: Robot, q: jax.Array) -> jax.Array:
    """(...) bool: all joint values finite and inside `checked_limits` (traceable).

    Continuous joints must already be wrapped into [-pi, pi] (`validate_q` does it on
    the host); an unwrapped value counts as out of range, hence as a collision."""
    lower, upper = (jnp.asarray(x) for x in checked_limits(robot, q.dtype))
    lower, upper = jnp.broadcast_to(lower, q.shape), jnp.broadcast_to(upper, q.shape)
    return jnp.all(jnp.isfinite(q) & (q >= lower) & (q <= upper), axis=-1)


def invalid_values(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(..., n_joints) bool, host side: NaN, infinite or outside `checked_limits`.

    Args:
      q: (..., n_joints) floating joint values, SI units, continuous joints wrapped
        (`wrap_continuous`).
    """
    lower, upper = checked_limits(robot, q.dtype)
    return ~np.isfinite(q) | (q < lower) | (q > upper)


def wrap_continuous(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Continuous joints wrapped into [-pi, pi], computed in float64 (at least q's
    own precision) and returned in q's dtype.

    Wrapping before any cast to float32 keeps the angle: float32 cannot hold 1,000
    turns plus a few millimetres of arc, float64 can; and the turns are removed with
    float64's 2 pi, as float32's differs from 2 pi by 1.7e-7 rad.

    Args:
      q: (..., n_joints) floating joint values, SI units.

    Returns:
      (..., n_joints) of q's dtype; a new array where the robot has continuous joints.
    """
    continuous = _continuous_mask(robot)
    if not continuous.any():
        return q
    wide = q.astype(np.promote_types(q.dtype, np.float64))  # float32(2 pi) != 2 pi
    wrapped = (np.mod(wide + np.pi, 2 * np.pi) - np.pi).astype(q.dtype)
    return np.where(continuous, wrapped, q)


@functools.lru_cache(maxsize=None)
def _continuous_mask(robot: Robot) -> np.ndarray:
    return np.array([t == "continuous" for t in robot.joint_types], bool)


class InvalidJointValueError(ValueError):
    """A joint value that is NaN, infinite or outside `checked_limits` (`validate_q`).

    The message is the Python API's (it names `on_invalid="collision"`); `describe()`
    is the value and its limits alone, for callers that name the state and the remedy
    their own way.
    """

    def __init__(self, state, joint, value, lower, upper, unit, count):
        self.state: tuple[int, ...] = tuple(state)
        """Index of the first invalid state in q's batch shape (`()` for one state)."""
        self.joint: str = joint
        """Name of its first invalid joint."""
        self.value: float = value
        """That joint's value (continuous joints wrapped), SI units."""
        self.lower: float = lower
        """The joint's lower limit as checked (`checked_limits`, before the tolerance)."""
        self.upper: float = upper
        """Its upper limit."""
        self.unit: str = unit
        """`m` (prismatic joint) or `rad`."""
        self.count: int = count
        """Invalid states in q."""
        super().__init__(
            f"invalid joint value {value!r} for {joint} in state {self.state}: limits are "
            f"[{lower:.6g}, {upper:.6g}] (SI units); {count} invalid state(s). "
            f"Pass on_invalid='collision' to report such states as colliding instead."
        )

    def __reduce__(self):
        fields = (self.state, self.joint, self.value, self.lower, self.upper, self.unit)
        return type(self), (*fields, self.count)

    def describe(self) -> str:
        """`LF.lift = 0.9 m is outside its limits [0, 0.5] m` (or `= nan is not a
        finite number`)."""
        limits = f"[{self.lower:.6g}, {self.upper:.6g}] {self.unit}"
        if not np.isfinite(self.value):
            return f"{self.joint} = {self.value} is not a finite number (limits {limits})"
        return f"{self.joint} = {self.value:.6g} {self.unit} is outside its limits {limits}"


def _invalid_value_error(robot: Robot, q: np.ndarray, bad: np.ndarray) -> InvalidJointValueError:
    """The error for (..., n_joints) q whose (..., n_joints) `bad` marks invalid values."""
    flat = bad.reshape(-1, robot.n_joints)
    state, joint = (int(i) for i in np.argwhere(flat)[0])
    lower, upper = robot.sample_range
    return InvalidJointValueError(
        tuple(int(i) for i in np.unravel_index(state, q.shape[:-1])),
        robot.joint_names[joint],
        float(q.reshape(-1, robot.n_joints)[state, joint]),
        float(lower[joint]),
        float(upper[joint]),
        "m" if robot.joint_types[joint] == "prismatic" else "rad",
        int(flat.any(-1).sum()),
    )


def validate_q(robot: Robot, q, *, on_invalid: str = "raise") -> np.ndarray:
    """Check and normalise host-side joint values: the one entry of every checker.

    Continuous joints are wrapped into [-pi, pi] in the input's own precision
    (`wrap_continuous`), before any cast; then shape, finiteness and
    `checked_limits` are checked.

    Args:
      q: (..., n_joints) joint values, SI units.
      on_invalid: `"raise"` (default) or `"collision"` (invalid states are reported
        as colliding by the checkers).

    Returns:
      q as a floating NumPy array of its own precision (integers: float32), continuous
      joints wrapped.

    Raises:
      ValueError: wrong shape or dtype (`joint_dtype`).
      InvalidJointValueError: with `on_invalid="raise"`, a NaN, infinite or out-of-limit
        value (the message names the joint and the state index).
    """
    if on_invalid not in ("raise", "collision"):
        raise ValueError(f"on_invalid must be 'raise' or 'collision', got {on_invalid!r}")
    try:
        arr = np.asarray(q)
    except ValueError as err:  # ragged nested lists
        raise ValueError(f"q must be an array of shape (..., {robot.n_joints}): {err}") from None
    arr = arr.astype(joint_dtype(arr.dtype), copy=False)
    if arr.ndim < 1 or arr.shape[-1] != robot.n_joints:
        raise ValueError(
            f"q must have shape (..., {robot.n_joints}) with joints "
            f"{robot.joint_names[:2]}...; got shape {arr.shape}"
        )
    arr = wrap_continuous(robot, arr)
    if on_invalid == "raise":
        bad = invalid_values(robot, arr)
        if bad.any():
            raise _invalid_value_error(robot, arr, bad)
    return arr


def robot_home(robot: Robot, dtype=np.float32) -> np.ndarray:
    """(n_joints,) a configuration inside the limits (mid-range; used for padding)."""
    lower, upper = robot.sample_range
    return ((lower + upper) / 2).astype(dtype)
