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
certified clearances of its ends (`certified_clearance`: `exact_check`'s certified
lower bounds less an allowance for float32 pose rounding; never its distance
estimates, which may exceed the true distance by GJK's tolerance). Otherwise it is
cut at inner points (checked exactly) and the pieces are tried again, down to
`resolution`; what still cannot be certified is reported as (motion, t0, t1)
parameter intervals. A motion with a colliding end or
inner point is not free: it is reported at once, with what was left of it
uncertified, and not cut further.

All motions are cut together: each round checks the inner points of every open piece
of every motion in one `exact_check`, padded to the fixed sizes of
`batching.padded_chunks` (each size compiles once). A round cuts each piece at k
points, k filling the round's padded batch: bisection (k = 1) when the pieces alone
fill it, more points for few pieces, so one motion takes few rounds (and pads to
`batching.TINY`, not 64). `check_motions` is the planner's primitive (N motions in one
call); `paths.check_path` and `paths.check_paths` certify the segments of paths with
the same function.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from tqdm.auto import tqdm

from ..batching import latency_chunk, padded_size
from ..robots.kinematics import motion_bounds
from ..robots.types import Robot
from .exact import DEFAULT_CHUNK, exact_check_validated
from .limits import validate_q, wrap_continuous

DISTANCE_ABSOLUTE_ERROR = 1e-4
"""Allowance (m) for float32 rounding between the true distance of the colliders at a
state and the certified lower bound computed on their float32 poses. The poses are
taken relative to the robot (`kinematics.robot_centre`), so the rounding scales with
the robot's size R, not with its distance from T0's origin: about L * eps * R for a
chain of L links (2e-6 m for L = 8, R = 2 m), 1e-4 m being met up to R * L of some
800 m (a 100 m robot of 8 links); the bound's own rounding is a few eps * R."""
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


def certified_clearance(lower_bound, collision) -> np.ndarray:
    """float64 lower bound (m) on the true distance from `exact_check`'s float32
    certified `lower_bound` (`pair_lower_bound`, any shape) and `collision` (same
    shape): -inf where colliding."""
    d = np.where(collision, -np.inf, np.asarray(lower_bound).astype(np.float64))
    return d - DISTANCE_ABSOLUTE_ERROR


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
) -> tuple[np.ndarray, list, np.ndarray]:
    """Subdivision of every motion at once, one `exact_check` per round.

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
      the motions not certified, merged and sorted; (N,) bool, an end or an inner point of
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
        # Each open piece is cut at k interior points, k filling the round's padded
        # batch (bisection, k = 1, once the pieces alone fill it): the same work per
        # round, and few rounds for few motions.
        chunk = latency_chunk(len(s), size)
        k = max(1, padded_size(len(s), chunk) // len(s))
        frac = np.arange(1, k + 1) / (k + 1)  # (k,)
        inner = a[:, None] + frac[:, None] * (b - a)[:, None]  # (P, k, n_joints)
        flat = wrap_continuous(robot, inner.reshape(-1, a.shape[1])).astype(np.float32)
        r = exact_check_validated(robot, flat, pairs=robot.pairs, chunk_size=chunk)
        dm = certified_clearance(r.pair_lower_bound, r.pair_collision).reshape(len(s), k, -1)
        # An inner point that collides shows its motion is not free: what is left of
        # the motion is reported, and none of it is split further.
        dead = np.isin(s, s[~np.all(np.isfinite(dm), axis=(1, 2))])
        colliding[s[dead]] = True
        report([x[dead] for x in todo])
        keep = ~dead
        todo = _pieces([x[keep] for x in todo], inner[keep], dm[keep], frac)
    return certified, _merged(uncertified), colliding


def _pieces(items, inner: np.ndarray, dm: np.ndarray, frac: np.ndarray) -> tuple:
    """The next round's work items: each of the P motions' pieces `items` (motion index,
    t0, t1, q0, q1, d0, d1) cut at its k interior points `inner` (P, k, n_joints), of
    clearances `dm` (P, k, n_pairs), at the fractions `frac` (k,) -> P * (k + 1) pieces."""
    s, t0, t1, a, b, da, db = items
    k = len(frac)
    nodes_q = np.concatenate([a[:, None], inner, b[:, None]], 1)  # (P, k + 2, n_joints)
    nodes_d = np.concatenate([da[:, None], dm, db[:, None]], 1)
    nodes_t = np.concatenate([t0[:, None], t0[:, None] + frac * (t1 - t0)[:, None], t1[:, None]], 1)

    def ends(x, end):  # (P, k + 2, ...) nodes -> (P * (k + 1), ...) piece ends
        x = x[:, 1:] if end else x[:, :-1]
        return x.reshape((-1,) + x.shape[2:])

    return (
        np.repeat(s, k + 1),
        ends(nodes_t, False),
        ends(nodes_t, True),
        ends(nodes_q, False),
        ends(nodes_q, True),
        ends(nodes_d, False),
        ends(nodes_d, True),
    )


def end_clearances(robot: Robot, states: np.ndarray, *, progress=False):
    """Exact verdicts and clearances of validated states (checked without validating
    again: an invalid state is a collision).

    Args:
      robot: the robot.
      states: (S, n_joints) float64 states from `validate_q` (continuous joints
        wrapped), SI units.
      progress: as for `exact_check`.

    Returns:
      (collision (S,) bool, clearance (S, n_pairs) float64 metres, -inf where the pair
      collides).
    """
    res = exact_check_validated(
        robot,
        states.astype(np.float32),
        pairs=robot.pairs,
        progress=progress,
        chunk_size=latency_chunk(len(states), DEFAULT_CHUNK),
    )
    return res.collision, certified_clearance(res.pair_lower_bound, res.pair_collision)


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
    collision, lower = end_clearances(robot, np.concatenate([a, b]), progress=progress)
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


OMPL_RESOLUTION = 0.01
"""OMPL's default state validity checking resolution, a fraction of the maximum extent."""


def joint_box_extent(robot: Robot) -> float:
    """OMPL's maximum extent of the joint box (m and rad mixed, as OMPL mixes them):
    the diagonal of `robot.sample_range`."""
    lo, hi = robot.sample_range
    return float(np.linalg.norm(hi - lo))


def discrete_motion_states(
    q0: np.ndarray, q1: np.ndarray, extent: float, resolution: float = OMPL_RESOLUTION
) -> list[np.ndarray]:
    """Per motion of (N, n_joints) q0 -> q1, the (k, n_joints) states that OMPL's
    `DiscreteMotionValidator` checks, in its order: the end, then j / n for
    j = 1 .. n - 1 (the start is a valid tree state), n = ceil(L / (resolution *
    extent)), L the Euclidean norm of q1 - q0. The baseline the certificate of
    `check_motions` is compared with."""
    out = []
    for a, b in zip(q0, q1, strict=True):
        pieces = max(1, math.ceil(np.linalg.norm(b - a) / (resolution * extent)))
        t = np.concatenate([[1.0], np.arange(1, pieces) / pieces])[:, None]
        out.append(a + t * (b - a))
    return out


MAX_SAMPLES = 4000
"""`motion_samples` gives at most this many states per motion."""


def motion_samples(q0: np.ndarray, q1: np.ndarray, step: float, t0=0.0, t1=1.0) -> np.ndarray:
    """(S, n_joints) states on the straight motion q0 -> q1 at parameters t0 .. t1, ends
    included, spaced at most `step` (m or rad) in any joint (at most MAX_SAMPLES,
    evenly spaced): how a judge samples a motion densely."""
    span = float(np.max(np.abs(q1 - q0))) * (t1 - t0)
    n = int(min(MAX_SAMPLES, max(2, np.ceil(span / step) + 1)))
    t = np.linspace(t0, t1, n)[:, None]
    return q0 + t * (q1 - q0)
