"""Segment mode of `check_path`: no work on a segment once a state on it collides, one
interval per uncertified stretch, and every certified segment free by coal."""

import numpy as np
import pytest

from dlgjk_jax._src.checking import motions, paths
from dlgjk_jax._src.checking.exact import exact_check
from dlgjk_jax.judges import coal_pair_distances

ON_SEGMENT_M = 1e-5  # a float32 midpoint lies this close (m or rad) to its float64 segment
JUDGE_STATES = 50  # interpolated states per certified segment that coal checks
FREE_PATH_SEED = 1  # 64 uniform states, 20 of them free: some segments collide, most do not

# Two free four_arm states (rounded uniform samples). On the segment between them RF and
# RS collide for t in about (0.08, 0.33), met at the second round of midpoints, while
# the far half, where LF and LS close in to 4 mm, takes 60 more midpoints to certify
# (the code before this test checked 63 midpoints in 7 rounds).
START = [0.242, -0.147, -0.887, -1.371, 0.49, 1.397, 1.19, 0.653,
         0.388, 1.21, 0.428, 0.991, 0.171, -1.253, 0.003, -0.017]  # fmt: skip
END = [0.376, -1.306, -1.182, 1.448, 0.437, 0.981, -0.99, -1.31,
       0.136, -0.196, -0.906, 0.753, 0.448, 0.842, -1.366, -0.67]  # fmt: skip
COLLIDING_T = 0.2  # coal: RF and RS penetrate by 5 cm here
MIDPOINT_BOUND = 8  # inner points checked before the stop (bisection: 1 + 2 + 4 = 7;
# one round cutting the one piece at batching.TINY = 8 points, as the code does: 8)
ROUND_BOUND = 3  # exact_check calls on inner points


class CountingCheck:
    """Wraps the exact check where paths and motions call it (`exact_check_validated`):
    records the states and verdicts of every call."""

    def __init__(self, monkeypatch):
        self.exact_check = paths.exact_check_validated
        self.calls = []  # (states (n, n_joints), collision (n,))
        monkeypatch.setattr(paths, "exact_check_validated", self)
        monkeypatch.setattr(motions, "exact_check_validated", self)

    def __call__(self, robot, q, **kwargs):
        res = self.exact_check(robot, q, **kwargs)
        self.calls.append((np.asarray(q, np.float64), np.asarray(res.collision)))
        return res


def segment_of(path, states):
    """(n,) index of the segment of `path` (T, n_joints) each of `states` lies on."""
    start, step = path[:-1], np.diff(path, axis=0)
    rel = states[:, None] - start[None]  # (n, T - 1, n_joints)
    t = np.clip((rel * step).sum(-1) / (step * step).sum(-1), 0, 1)
    off = np.linalg.norm(rel - t[..., None] * step, axis=-1)
    seg = off.argmin(1)
    assert (off[np.arange(len(states)), seg] < ON_SEGMENT_M).all()
    return seg


@pytest.fixture(scope="module")
def free_path(robot):
    """(20, n_joints) float64 random free states of four_arm, in sampling order."""
    rng = np.random.default_rng(FREE_PATH_SEED)
    q = rng.uniform(robot.lower, robot.upper, (64, robot.n_joints))
    return q[~exact_check(robot, q.astype(np.float32)).collision]


def test_a_segment_stops_at_its_first_colliding_midpoint(robot, monkeypatch):
    path = np.array([START, END])
    assert coal_pair_distances(robot, path[0] + COLLIDING_T * (path[1] - path[0])).min() < 0
    counter = CountingCheck(monkeypatch)
    res = paths.check_path(robot, path, segments=True)
    midpoints = counter.calls[1:]  # the first call checks the path's own states
    assert sum(len(q) for q, _ in midpoints) <= MIDPOINT_BOUND
    assert len(midpoints) <= ROUND_BOUND
    assert not res.collision.any() and not res.segment_certified[0]
    assert len(res.uncertified) == 1 and res.uncertified[0][0] == 0


def test_no_midpoint_is_checked_on_a_segment_known_to_collide(robot, free_path, monkeypatch):
    counter = CountingCheck(monkeypatch)
    paths.check_path(robot, free_path, segments=True)
    (_, at_states), *rounds = counter.calls
    known = np.flatnonzero(at_states[:-1] | at_states[1:])  # a colliding end state
    found = wasted = 0
    for q, collision in rounds:
        seg = segment_of(free_path, q)
        wasted += int(np.isin(seg, known).sum())
        found += int(collision.sum())
        known = np.union1d(known, seg[collision])
    assert found > 0  # some segment between free states collides
    assert wasted == 0


def test_uncertified_intervals_are_merged_and_sorted(robot, free_path):
    res = paths.check_path(robot, free_path, segments=True)
    u = res.uncertified
    assert u == sorted(u)
    assert all(0 <= t0 < t1 <= 1 for _, t0, t1 in u)
    for (i, _, end), (j, start, _) in zip(u, u[1:], strict=False):
        assert i != j or start > end, (i, end, start)  # apart, not touching
    assert {i for i, _, _ in u} == set(np.flatnonzero(~res.segment_certified).tolist())


def test_certified_segments_are_free_by_coal(robot, free_path):
    """The safety rule, judged by coal's float64 distances (holds before and after)."""
    res = paths.check_path(robot, free_path, segments=True)
    done = np.flatnonzero(res.segment_certified)
    assert 0 < len(done) < len(free_path) - 1
    t = np.linspace(0, 1, JUDGE_STATES)[:, None]
    for i in done:
        states = free_path[i] + t * (free_path[i + 1] - free_path[i])
        clearance = np.array([coal_pair_distances(robot, s).min() for s in states])
        assert (clearance > 0).all(), (i, t[clearance <= 0, 0])


def test_with_a_checker_segment_mode_checks_each_state_once(robot, free_path, monkeypatch):
    """Every state of the path is checked exactly once (by the exact check whose
    clearances the segments need), not by the checker's first level and then again."""
    from dlgjk_jax import DLGJK

    checker = DLGJK.pretrained(robot)
    monkeypatch.setattr(checker, "check_validated", lambda *a, **k: pytest.fail("checked twice"))
    counter = CountingCheck(monkeypatch)
    res = paths.check_path(robot, free_path, checker=checker, segments=True)
    at_states = counter.calls[0][0]
    np.testing.assert_array_equal(at_states, free_path.astype(np.float32))
    assert not any(
        len(q) == len(free_path) and np.array_equal(q, at_states) for q, _ in counter.calls[1:]
    )
    assert res.segment_certified is not None and res.certified
