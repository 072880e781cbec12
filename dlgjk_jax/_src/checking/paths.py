"""Checks of planned paths: one `(T, n_joints)` path, or a batch `(B, T, n_joints)`.

State mode (the paper's Fig. 18): every state is checked (by `DLGJK` when given,
else by `exact_check`), reporting per-state verdicts, the first colliding index and
the GJK calls per pair.

Segment mode (beyond the paper): a planned path moves continuously, here linearly in
joint space, between its states, and each segment is a motion certified by
`motions.certify_motions` (the motion bound and bisection). The segments of every
path of a batch are certified together: one exact check of all states (a `DLGJK`
given is not used: every state needs its exact clearance), then one per
bisection round over all open pieces of all paths, padded to the fixed sizes of
`batching.padded_chunks` and streamed in chunks no larger than the batch's own: each
size compiles once, and no round compiles one larger than the states did.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from tqdm.auto import tqdm

from ..batching import padded_size
from ..robots.types import Robot
from .exact import DEFAULT_CHUNK, exact_check_validated
from .limits import robot_home, validate_q
from .motions import DEFAULT_RESOLUTION, certified_clearance, certify_motions, check_resolution


class PathResult(NamedTuple):
    """Verdicts for one path of T states (`check_path`)."""

    collision: np.ndarray
    """(T,) bool per state."""
    first_collision: int
    """Index of the first colliding state, -1 where none collides (as `PathsResult`)."""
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


class PathsResult(NamedTuple):
    """Verdicts for a batch of B paths of T states each (`check_paths`)."""

    collision: np.ndarray
    """(B, T) bool per state."""
    first_collision: np.ndarray
    """(B,) int index of each path's first colliding state, -1 where none collides."""
    gjk_calls: np.ndarray
    """(n_pairs,) states sent to GJK per pair, all paths together."""
    segment_certified: np.ndarray | None
    """(B, T - 1) bool, segment mode: the motion from state i to i + 1 of path b is
    certified free."""
    uncertified: list
    """Segment mode: (b, i, t0, t1) parameter intervals of segment i of path b left
    uncertified, sorted; touching intervals of one segment are merged."""
    free: np.ndarray
    """(B,) bool: no state collides and, in segment mode, every segment is certified."""
    certified: bool = True
    """As `PathResult.certified`."""


def has_demo_path(robot: Robot) -> bool:
    """Whether `demo_path` is defined for the robot: four_arm (from its D-H file)."""
    return robot.name == "four_arm" and robot.has_motor_grid


def demo_path(robot: Robot, n_states: int = 800) -> np.ndarray:
    """(n_states, n_joints) a smooth working path of the front arms: LF and RF swing their shoulders
    and lifts through the shared workspace (other joints at rest). SI units.

    Raises:
      ValueError: the robot has no demo path (`has_demo_path`).
    """
    if not has_demo_path(robot):
        raise ValueError(f"the demo's working path is four_arm's; robot {robot.name!r} has none")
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


def resample_path(path, n_states: int) -> np.ndarray:
    """(n_states, n_joints) float64 states along a path: every waypoint kept, the others
    spread over its straight segments.

    A planner's path has a few waypoints; a controller or a batch of rollouts wants T
    states. Each segment of the path gets one or more equal pieces, the pieces going
    one at a time to the segment whose pieces are longest (joint-space Euclidean
    length, as OMPL measures it), so the longest piece is as short as it can be. Every
    new segment lies on one of the path's own segments: no corner is cut, and what
    `check_path(path, segments=True)` certified stays certified.

    Args:
      path: (T, n_joints) waypoints, SI units, T >= 1.
      n_states: states wanted, >= max(T, 2) (a one-state path gives copies of it).

    Raises:
      ValueError: a shape other than (T, n_joints), non-finite values, or n_states
        below max(T, 2).
    """
    import heapq

    q = np.asarray(path, np.float64)
    if q.ndim != 2 or len(q) == 0:
        raise ValueError(f"path must have shape (T, n_joints) with T >= 1, got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError("path holds values that are not finite numbers")
    if not (isinstance(n_states, (int, np.integer)) and n_states >= max(len(q), 2)):
        raise ValueError(
            f"n_states must be an integer >= {max(len(q), 2)} (every one of the path's "
            f"{len(q)} waypoints is kept), got {n_states!r}"
        )
    if len(q) == 1:
        return np.repeat(q, n_states, 0)
    lengths = np.linalg.norm(np.diff(q, axis=0), axis=1)
    pieces = np.ones(len(lengths), int)
    heap = [(-length, i) for i, length in enumerate(lengths)]
    heapq.heapify(heap)
    for _ in range(n_states - len(q)):  # one more piece for the longest-pieced segment
        _, i = heapq.heappop(heap)
        pieces[i] += 1
        heapq.heappush(heap, (-lengths[i] / pieces[i], i))
    out = [q[i] + np.arange(p)[:, None] / p * (q[i + 1] - q[i]) for i, p in enumerate(pieces)]
    return np.concatenate(out + [q[-1:]])


def check_paths(
    robot: Robot,
    paths,
    *,
    checker=None,
    segments: bool = True,
    resolution: float = DEFAULT_RESOLUTION,
    on_invalid: str = "raise",
    progress: bool = False,
) -> PathsResult:
    """Check a batch of planned paths in one call (a planner's candidate set, the
    rollouts of sampling-based MPC).

    All B * T states are validated once and go to one exact check (or, without
    segments, to `checker`'s), and in segment mode all B * (T - 1) segments are
    certified together (`motions.certify_motions`): no Python loop over paths.

    Args:
      robot: the robot.
      paths: (B, T, n_joints) joint values, SI units (m, rad), T >= 1.
      checker: a `DLGJK` for the state verdicts (default: `exact_check`); not used
        in segment mode, where every state needs its exact clearance anyway.
      segments: certify the motion between consecutive states (default True).
      resolution: smallest segment piece (largest joint change, m or rad) to split.
      on_invalid: `"raise"` or `"collision"` (see `checking.limits.validate_q`).
      progress: progress bars on stderr.

    Returns:
      `PathsResult`.

    Raises:
      ValueError: a shape other than (B, T, n_joints), no states, a bad resolution, or
        invalid values with `on_invalid="raise"`.
    """
    states = validate_q(robot, paths, on_invalid=on_invalid)  # continuous joints wrapped
    if states.ndim != 3:
        raise ValueError(f"paths must have shape (B, T, {robot.n_joints}), got {states.shape}")
    if states.shape[0] == 0 or states.shape[1] == 0:
        raise ValueError(f"paths of shape {states.shape} hold no states: nothing to check")
    check_resolution(resolution)
    n_paths, n_states = states.shape[:2]
    flat = states.reshape(-1, robot.n_joints).astype(np.float32)
    if checker is not None and not segments:
        res = checker.check_validated(flat, progress=progress)
        calls = np.asarray(res.gjk_calls)
        trusted = bool(res.certified)
    else:  # segments need every state's exact clearance: the checker would save nothing
        res = exact_check_validated(robot, flat, pairs=robot.pairs, progress=progress)
        calls = np.full(len(robot.pairs), len(flat))
        trusted = True
    collision = np.asarray(res.collision).reshape(n_paths, n_states)
    first = np.where(collision.any(1), collision.argmax(1), -1)
    if not segments:
        return PathsResult(collision, first, calls, None, [], ~collision.any(1), trusted)

    lower = certified_clearance(res.pair_lower_bound, res.pair_collision)
    lower = lower.reshape(n_paths, n_states, -1)
    # The motion between states is the straight line between the values as given
    # (continuous joints unwrapped: 3.1 -> 3.2 rad is a short turn, not a long one),
    # in float64; the midpoints are wrapped before they are cast to float32.
    raw = np.asarray(paths, np.float64)

    def segment_ends(x, end):  # (B, T, ...) -> (B * (T - 1), ...): starts or ends
        x = x[:, 1:] if end else x[:, :-1]
        return x.reshape((-1,) + x.shape[2:])

    bar = tqdm(desc="segments", unit="segment", disable=not progress, leave=False)
    ok, pieces, _ = certify_motions(
        robot,
        segment_ends(raw, False),
        segment_ends(raw, True),
        segment_ends(lower, False),
        segment_ends(lower, True),
        resolution=resolution,
        size=padded_size(len(flat), DEFAULT_CHUNK),
        bar=bar,
    )
    bar.close()
    per_path = max(n_states - 1, 1)
    ok = ok.reshape(n_paths, n_states - 1) & ~collision[:, :-1] & ~collision[:, 1:]
    uncertified = [(k // per_path, k % per_path, t0, t1) for k, t0, t1 in pieces]
    free = ~collision.any(1) & ok.all(1)
    return PathsResult(collision, first, calls, ok, uncertified, free, trusted)


def check_path(
    robot: Robot,
    path,
    *,
    checker=None,
    segments: bool = False,
    resolution: float = DEFAULT_RESOLUTION,
    on_invalid: str = "raise",
    progress: bool = False,
) -> PathResult:
    """Check one planned path (`check_paths` for a batch of one).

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
    shape = np.shape(path)
    if len(shape) != 2:
        raise ValueError(f"path must have shape (T, {robot.n_joints}), got {shape}")
    if shape[0] == 0:
        raise ValueError("the path has no states: nothing to check")
    res = check_paths(
        robot,
        np.asarray(path)[None],
        checker=checker,
        segments=segments,
        resolution=resolution,
        on_invalid=on_invalid,
        progress=progress,
    )
    first = int(res.first_collision[0])
    return PathResult(
        res.collision[0],
        first,
        res.gjk_calls,
        None if res.segment_certified is None else res.segment_certified[0],
        [(i, t0, t1) for _, i, t0, t1 in res.uncertified],
        res.certified,
    )
