"""Certified checks of straight joint-space motions `q0 -> q1`, many at once.

A planner moves the robot linearly in joint space between two states. Along such a
motion no collider point of arm x moves by more than

    M_x = sum_k |q1_k - q0_k| * rho_k,

over the joints k of arm x, with rho_k = 1 for a prismatic joint and, for a revolute
joint, a bound on the distance of the arm's collider points from its axis at any
configuration (`robots.kinematics.motion_bounds`). Distances are 1-Lipschitz in such
motions, so for the arm pair (a, b) and t in [0, 1],

    d(t) >= max(d0 - M t, d1 - M (1 - t)) >= (d0 + d1 - M) / 2,   M = M_a + M_b.

A motion is certified free when d0 + d1 > M for every arm pair, with d0 and d1 the
certified clearances of its ends (`certified_clearance`: the float32 distances less
their error bounds). Otherwise it is split at its midpoint (checked exactly) and both
halves are tried again, down to `resolution`; what still cannot be certified is
reported as (motion, t0, t1) parameter intervals. A motion with a colliding end or
midpoint is not free: it is reported at once, with what was left of it uncertified,
and not split further.

All motions are bisected together: each round checks the midpoints of every open
piece of every motion in one `exact_check` (fixed padded sizes of
`batching.padded_chunks`, so each size compiles once). `check_motions` is the
planner's primitive (N motions in one call); `paths.check_path` and
`paths.check_paths` certify the segments of paths with the same function.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from tqdm.auto import tqdm

from ..batching import padded_size
from ..geometry.gjk_distance import RELATIVE_GAP_EPS
from ..robots.kinematics import motion_bounds
from ..robots.types import Robot
from .exact import DEFAULT_CHUNK, exact_check
from .limits import validate_q, wrap_continuous

DISTANCE_RELATIVE_ERROR = RELATIVE_GAP_EPS * float(np.finfo(np.float32).eps)
"""GJK's relative gap criterion in float32 (gjk.RELATIVE_GAP_EPS * eps)."""
DISTANCE_ABSOLUTE_ERROR = 1e-4
"""Absolute allowance (m) for float32 GJK tolerance and pose rounding."""
DEFAULT_RESOLUTION = 1e-3
"""Smallest piece of a motion (its largest joint change, m or rad) that is split."""


class MotionResult(NamedTuple):
    """Verdicts for N straight joint-space motions `q0[i] -> q1[i]`."""

    certified: np.ndarray
    """(N,) bool: the whole motion, both ends included, is certified free."""
    collision: np.ndarray
    """(N, 2) bool: exact verdict of the start and the end state."""
    colliding: np.ndarray
    """(N,) bool: an end or a checked point between them collides (`exact_check`): the
    motion is known to collide, not only uncertified."""
    uncertified: list
    """(i, t0, t1) parameter intervals of motion i left uncertified, sorted; touching
    intervals of one motion are merged. Empty for every certified motion."""


def certified_clearance(distance, collision) -> np.ndarray:
    """float64 lower bound (m) on the true distance from `exact_check`'s float32
    `distance` (any shape) and `collision` (same shape): -inf where colliding."""
    d = np.where(collision, -np.inf, np.asarray(distance).astype(np.float64))
    return d * (1 - DISTANCE_RELATIVE_ERROR) - DISTANCE_ABSOLUTE_ERROR


def _pair_motion(robot: Robot, dq: np.ndarray) -> np.ndarray:
    """(S, n_pairs) bound M (m) on the relative collider motion of each arm pair of
    `robot.pairs` over motions dq (S, n_joints), SI units."""
    moved = np.abs(dq) * motion_bounds(robot)
    per_arm = moved @ robot.arm_joints().T.astype(moved.dtype)
    idx = np.array([[robot.arm_index(a), robot.arm_index(b)] for a, b in robot.pairs])
    return per_arm[:, idx[:, 0]] + per_arm[:, idx[:, 1]]


def _merged(intervals) -> list:
    """(i, t0, t1) intervals sorted, those of one motion i that touch or overlap merged."""
    out = []
    for i, t0, t1 in sorted(intervals):
        if out and out[-1][0] == i and t0 <= out[-1][2]:
            out[-1] = (i, out[-1][1], max(out[-1][2], t1))
        else:
            out.append((i, t0, t1))
    return out


def certify_motions(
    robot: Robot,
    q0: np.ndarray,
    q1: np.ndarray,
    d0: np.ndarray,
    d1: np.ndarray,
    *,
    resolution: float,
    size: int,
    bar=None,
) -> tuple[np.ndarray, list]:
    """Bisection of every motion at once, one `exact_check` per round.

    Args:
      robot: the robot.
      q0, q1: (N, n_joints) float64 start and end states as given (continuous joints
        unwrapped: 3.1 -> 3.2 rad is a short turn), SI units.
      d0, d1: (N, n_pairs) float64 `certified_clearance` of the ends, metres.
      resolution: smallest piece (largest joint change, m or rad) to split further.
      size: the largest `exact_check` chunk of a round (`batching.padded_chunks`).
      bar: a tqdm bar counting the pieces of each round, or None.

    Returns:
      (certified, uncertified, colliding): (N,) bool; the (i, t0, t1) intervals of
      the motions not certified, merged and sorted; (N,) bool, an end or a midpoint of
      the motion collides.
    """
    n = len(q0)
    # work items: (motion index, t0, t1, q0, q1, d0, d1)
    todo = (np.arange(n), np.zeros(n), np.ones(n), q0, q1, d0, d1)
    certified = np.ones(n, bool)
    colliding = np.zeros(n, bool)
    uncertified = []

    def report(items):  # the items' motions are not certified; their intervals are listed
        s, t0, t1 = items[:3]
        certified[s] = False
        uncertified.extend(zip(s.tolist(), t0.tolist(), t1.tolist(), strict=True))

    while len(todo[0]):
        if bar is not None:
            bar.update(len(todo[0]))
        s, t0, t1, a, b, da, db = todo
        ok = np.all(da + db > _pair_motion(robot, b - a), axis=1)
        small = np.abs(b - a).max(1) <= resolution
        # An end that collides (or is invalid) is never certified: splitting cannot help.
        blocked = ~np.all(np.isfinite(da) & np.isfinite(db), axis=1)
        split = ~ok & ~small & ~blocked
        colliding[s[blocked]] = True
        report([x[~ok & ~split] for x in todo])
        if not split.any():
            break
        s, t0, t1, a, b, da, db = todo = tuple(x[split] for x in todo)
        mid = (a + b) / 2
        mid32 = wrap_continuous(robot, mid).astype(np.float32)  # wrap before the cast
        r = exact_check(robot, mid32, on_invalid="collision", chunk_size=size)
        dm = certified_clearance(r.pair_distance, r.pair_collision)
        # A midpoint that collides shows its motion is not free: what is left of the
        # motion is reported, and none of it is split further.
        dead = np.isin(s, s[~np.all(np.isfinite(dm), axis=1)])
        colliding[s[dead]] = True
        report([x[dead] for x in todo])
        s, t0, t1, a, b, da, db, mid, dm = (x[~dead] for x in (*todo, mid, dm))
        tm = (t0 + t1) / 2
        todo = tuple(
            np.concatenate(halves)
            for halves in ((s, s), (t0, tm), (tm, t1), (a, mid), (mid, b), (da, dm), (dm, db))
        )
    return certified, _merged(uncertified), colliding


def end_clearances(robot: Robot, states: np.ndarray, *, on_invalid: str, progress=False):
    """Exact verdicts and clearances of validated states.

    Args:
      robot: the robot.
      states: (S, n_joints) float64 states from `validate_q` (continuous joints
        wrapped), SI units.
      on_invalid: as for `exact_check`.
      progress: as for `exact_check`.

    Returns:
      (collision (S,) bool, clearance (S, n_pairs) float64 metres, -inf where the pair
      collides), and the `CheckResult`.
    """
    res = exact_check(robot, states.astype(np.float32), on_invalid=on_invalid, progress=progress)
    return res.collision, certified_clearance(res.pair_distance, res.pair_collision), res


def check_motions(
    robot: Robot,
    q0,
    q1,
    *,
    resolution: float = DEFAULT_RESOLUTION,
    on_invalid: str = "raise",
    progress: bool = False,
) -> MotionResult:
    """Certify N straight joint-space motions `q0[i] -> q1[i]` in one batched call.

    Args:
      robot: the robot.
      q0, q1: (N, n_joints) start and end states, SI units (m, rad). The motion is the
        straight line between the values as given (continuous joints unwrapped).
      resolution: smallest piece (largest joint change, m or rad) to split further;
        a piece this small that still cannot be certified is reported.
      on_invalid: `"raise"` (NaN, inf or out-of-limit values raise `ValueError`) or
        `"collision"` (such a motion is not certified).
      progress: a progress bar of the bisection rounds on stderr.

    Returns:
      `MotionResult`.

    Raises:
      ValueError: shapes other than (N, n_joints) or different, a resolution that is
        not a finite number > 0, or invalid values with `on_invalid="raise"`.
    """
    a = validate_q(robot, q0, on_invalid=on_invalid)
    b = validate_q(robot, q1, on_invalid=on_invalid)
    if a.ndim != 2 or a.shape != b.shape:
        raise ValueError(
            f"q0 and q1 must both have shape (N, {robot.n_joints}), got {a.shape} and {b.shape}"
        )
    check_resolution(resolution)
    n = len(a)
    collision, lower, _ = end_clearances(
        robot, np.concatenate([a, b]), on_invalid=on_invalid, progress=progress
    )
    raw0, raw1 = (np.asarray(x, np.float64) for x in (q0, q1))
    bar = tqdm(desc="motions", unit="piece", disable=not progress, leave=False)
    certified, uncertified, colliding = certify_motions(
        robot,
        raw0,
        raw1,
        lower[:n],
        lower[n:],
        resolution=resolution,
        size=padded_size(2 * n, DEFAULT_CHUNK),
        bar=bar,
    )
    bar.close()
    ends = np.stack([collision[:n], collision[n:]], axis=1)
    return MotionResult(certified & ~ends.any(1), ends, colliding | ends.any(1), uncertified)


def check_resolution(resolution) -> None:
    """Raise a ValueError unless `resolution` (m or rad) is a finite number > 0."""
    try:
        value = float(resolution)
    except (TypeError, ValueError):
        value = float("nan")
    if not 0 < value < float("inf"):
        raise ValueError(f"resolution must be a finite number > 0 (m or rad), got {resolution!r}")
