"""Checks of planned paths `(T, n_joints)`: per state, and certified between states.

State mode (the paper's Fig. 18): every state is checked (by `DLGJK` when given,
else by `exact_check`), reporting per-state verdicts, the first colliding index and
the GJK calls per pair.

Segment mode (beyond the paper): a planned path moves continuously, here linearly in
joint space, between its states. Along a segment from q0 to q1 no collider point of
arm x moves by more than

    M_x = sum_k |q1_k - q0_k| * rho_k,

over the joints k of arm x, with rho_k = 1 for a prismatic joint and, for a revolute
joint, a bound on the distance of the arm's collider points from its axis at any
configuration (`motion_bounds`). Distances are 1-Lipschitz in such motions, so for the
pair (a, b) and t in [0, 1], d(t) >= max(d0 - M t, d1 - M (1 - t)) >= (d0 + d1 - M) / 2
with M = M_a + M_b. A segment is certified free when d0 + d1 > M (with the distances'
error bounds subtracted); otherwise it is split at its midpoint (checked exactly),
down to `resolution`, and segments that still cannot be certified are reported. A
segment with a colliding end state or midpoint is not free: it is reported at once,
with what was left of it uncertified, and not split further. Each round checks the
midpoints of all segments in one `exact_check`, padded to the fixed sizes of
`batching.padded_chunks` and streamed in chunks no larger than the path's own batch:
each size compiles once, and no round compiles one larger than the path did.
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
from .limits import robot_home, validate_q, wrap_continuous

DISTANCE_RELATIVE_ERROR = RELATIVE_GAP_EPS * float(np.finfo(np.float32).eps)
"""GJK's relative gap criterion in float32 (gjk.RELATIVE_GAP_EPS * eps)."""
DISTANCE_ABSOLUTE_ERROR = 1e-4
"""Absolute allowance (m) for float32 GJK tolerance and pose rounding."""


class PathResult(NamedTuple):
    collision: np.ndarray
    """(T,) bool per state."""
    first_collision: int | None
    """Index of the first colliding state, or None."""
    gjk_calls: np.ndarray
    """(n_pairs,) states sent to GJK per pair (T each for the exact checker)."""
    segment_certified: np.ndarray | None
    """(T - 1,) bool, segment mode: the motion from state i to i + 1 is certified free."""
    uncertified: list
    """Segment mode: (i, t0, t1) parameter intervals of segment i left uncertified,
    sorted; touching intervals of one segment are merged."""
    certified: bool = True
    """Every "free" state verdict holds for the configuration as given (False only
    with a `DLGJK` built with `trust="grid-only"`)."""


def demo_path(robot: Robot, n_states: int = 800) -> np.ndarray:
    """(n_states, n_joints) a smooth working path of the front arms: LF and RF swing their shoulders
    and lifts through the shared workspace (other joints at rest). SI units."""
    t = np.linspace(0.0, 1.0, n_states)
    q = np.tile(robot_home(robot, np.float64), (n_states, 1))
    j = robot.joint_index
    q[:, j("LF", "lift")] = 0.35 + 0.14 * np.sin(2 * np.pi * t)
    q[:, j("RF", "lift")] = 0.2 - 0.15 * np.sin(2 * np.pi * t + 0.6)
    q[:, j("LF", "shoulder")] = -1.2 * np.sin(3 * np.pi * t)
    q[:, j("RF", "shoulder")] = -1.2 * np.sin(3 * np.pi * t + 0.4)
    for arm in ("LS", "RS"):  # side arms swung outwards, away from the front arms
        q[:, j(arm, "shoulder")] = -1.2
    return np.clip(q, robot.lower, robot.upper)


def _pair_motion(robot: Robot, pairs, dq: np.ndarray) -> np.ndarray:
    """(S, n_pairs) bound M on relative collider motion of each pair over segments dq (S, n)."""
    moved = np.abs(dq) * motion_bounds(robot)
    per_arm = moved @ robot.arm_joints().T.astype(moved.dtype)
    idx = np.array([[robot.arm_index(a), robot.arm_index(b)] for a, b in pairs])
    return per_arm[:, idx[:, 0]] + per_arm[:, idx[:, 1]]


def certified_clearance(distance, collision) -> np.ndarray:
    """float64 lower bound (m) on the true distance from `exact_check`'s float32
    `distance` (..., any shape) and `collision`: -inf where colliding."""
    d = np.where(collision, -np.inf, distance.astype(np.float64))
    return d * (1 - DISTANCE_RELATIVE_ERROR) - DISTANCE_ABSOLUTE_ERROR


def _merged(intervals) -> list:
    """(i, t0, t1) intervals sorted, those of one segment i that touch or overlap merged."""
    out = []
    for i, t0, t1 in sorted(intervals):
        if out and out[-1][0] == i and t0 <= out[-1][2]:
            out[-1] = (i, out[-1][1], max(out[-1][2], t1))
        else:
            out.append((i, t0, t1))
    return out


def _certify_segments(
    robot: Robot, raw: np.ndarray, lower: np.ndarray, *, resolution: float, size: int, bar
) -> tuple[np.ndarray, list]:
    """Bisection of every segment of a path at once, one `exact_check` per round.

    Args:
      robot: the robot.
      raw: (T, n_joints) float64 states as given (continuous joints unwrapped), SI units.
      lower: (T, n_pairs) float64 `certified_clearance` of the states, metres.
      resolution: smallest segment (max joint change, m or rad) to split further.
      size: the largest `exact_check` chunk of a round (`batching.padded_chunks`).
      bar: a tqdm bar counting the work items of each round.

    Returns:
      (certified, uncertified): (T - 1,) bool, and the (i, t0, t1) intervals of the
      segments not certified, merged and sorted.
    """
    pairs = robot.pairs
    seg = np.arange(len(raw) - 1)
    # work items: (segment index, t0, t1, q0, q1, d0, d1)
    todo = (seg, np.zeros(len(seg)), np.ones(len(seg)), raw[:-1], raw[1:], lower[:-1], lower[1:])
    certified = np.ones(len(seg), bool)
    uncertified = []

    def report(items):  # the items' segments are not certified; their intervals are listed
        s, t0, t1 = items[:3]
        certified[s] = False
        uncertified.extend(zip(s.tolist(), t0.tolist(), t1.tolist(), strict=True))

    while len(todo[0]):
        bar.update(len(todo[0]))
        s, t0, t1, q0, q1, d0, d1 = todo
        ok = np.all(d0 + d1 > _pair_motion(robot, pairs, q1 - q0), axis=1)
        small = np.abs(q1 - q0).max(1) <= resolution
        # An end that collides (or is invalid) is never certified: splitting cannot help.
        blocked = ~np.all(np.isfinite(d0) & np.isfinite(d1), axis=1)
        split = ~ok & ~small & ~blocked
        report([x[~ok & ~split] for x in todo])
        if not split.any():
            break
        s, t0, t1, q0, q1, d0, d1 = todo = tuple(x[split] for x in todo)
        mid = (q0 + q1) / 2
        mid32 = wrap_continuous(robot, mid).astype(np.float32)  # wrap before the cast
        r = exact_check(robot, mid32, on_invalid="collision", chunk_size=size)
        dm = certified_clearance(r.pair_distance, r.pair_collision)
        # A midpoint that collides shows its segment is not free: what is left of the
        # segment is reported, and none of it is split further.
        dead = np.isin(s, s[~np.all(np.isfinite(dm), axis=1)])
        report([x[dead] for x in todo])
        s, t0, t1, q0, q1, d0, d1, mid, dm = (x[~dead] for x in (*todo, mid, dm))
        tm = (t0 + t1) / 2
        todo = tuple(
            np.concatenate(pair)
            for pair in ((s, s), (t0, tm), (tm, t1), (q0, mid), (mid, q1), (d0, dm), (dm, d1))
        )
    return certified, _merged(uncertified)


def check_path(
    robot: Robot,
    path,
    *,
    checker=None,
    segments: bool = False,
    resolution: float = 1e-3,
    on_invalid: str = "raise",
    progress: bool = False,
) -> PathResult:
    """Check a planned path.

    Args:
      robot: the robot.
      path: (T, n_joints) joint values, SI units.
      checker: a `DLGJK` for state mode (default: `exact_check`).
      segments: also certify the motion between consecutive states.
      resolution: smallest segment (max joint change, m or rad) to split further.
      on_invalid: `"raise"` or `"collision"` (see `checking.limits.validate_q`).
      progress: progress bars on stderr (long paths; segment subdivision rounds).

    Returns:
      `PathResult`.
    """
    states = validate_q(robot, path, on_invalid=on_invalid)  # continuous joints wrapped
    if states.ndim != 2:
        raise ValueError(f"path must have shape (T, {robot.n_joints}), got {states.shape}")
    if len(states) == 0:
        raise ValueError("the path has no states: nothing to check")
    q = states.astype(np.float32)
    pairs = robot.pairs
    if checker is not None:
        res = checker.check(q, on_invalid=on_invalid, progress=progress)
        calls = np.asarray(res.gjk_states)
        trusted = bool(res.certified)
    else:
        res = exact_check(robot, q, on_invalid=on_invalid, progress=progress)
        calls = np.full(len(pairs), len(q))
        trusted = True
    hits = np.flatnonzero(res.collision)
    first = int(hits[0]) if len(hits) else None
    if not segments:
        return PathResult(res.collision, first, calls, None, [], trusted)

    exact = (
        res if checker is None else exact_check(robot, q, on_invalid=on_invalid, progress=progress)
    )
    lower = certified_clearance(exact.pair_distance, exact.pair_collision)
    # The motion between states is the straight line between the values as given
    # (continuous joints unwrapped: 3.1 -> 3.2 rad is a short turn, not a long one),
    # in float64; the midpoints are wrapped before they are cast to float32.
    raw = np.asarray(path, np.float64)
    bar = tqdm(desc="segments", unit="segment", disable=not progress, leave=False)
    certified, uncertified = _certify_segments(
        robot, raw, lower, resolution=resolution, size=padded_size(len(q), DEFAULT_CHUNK), bar=bar
    )
    bar.close()
    certified &= ~res.collision[:-1] & ~res.collision[1:]
    return PathResult(res.collision, first, calls, certified, uncertified, trusted)
