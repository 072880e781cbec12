"""`dlgjk bench motions`: certified motion checks (`check_motions`) against discrete
motion checking at OMPL's default resolution, on the same motions, in one run.

The motions are what a sampling planner asks about: a free start (a tree state) and
an end one RRTConnect step away, `OMPL_RANGE_FRACTION` of the state space's maximum
extent in a uniform random direction, clipped to the joint limits.

The peer is OMPL's `DiscreteMotionValidator` with its default state validity checking
resolution: a motion of length L (the Euclidean norm of q1 - q0, as OMPL's
RealVectorStateSpace measures it) is cut into n = ceil(L / (0.01 * max extent))
pieces, and its end and then the states at j / n, j = 1 .. n - 1, are checked in that
order, stopping at the first colliding one. Each state is checked by Pinocchio +
coal (`computeCollisions`, stopping at the first colliding pair), on the URDF's
original collision geometry and on our hulls; a robot without a URDF (four_arm) by
coal on our hulls, posed by float64 forward kinematics. The peers' configurations
and poses are computed before their clocks start (the peers' fastest use from
Python).

Verdicts: a motion we certify free must have no colliding state on the peers'
geometry (our hulls enclose the original geometry): `false_free`, bound 0. Motions
the discrete peer accepts and we do not certify are counted, and those where our
bisection found a colliding state are re-judged by the original-geometry peer at
dense samples of their uncertified intervals: motions that discrete checking accepts
although they collide between its checked states.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from ..checking.exact import exact_check
from ..checking.motions import (
    OMPL_RESOLUTION,
    check_motions,
    discrete_motion_states,
    joint_box_extent,
)
from ..robots.types import Robot
from .result import BenchResult

OMPL_RANGE_FRACTION = 0.2
"""RRTConnect's default range (`configurePlannerRange`), a fraction of the maximum extent."""
JUDGE_STATES = 64
"""Samples of an uncertified interval re-judged on the original geometry."""
LATENCY_MOTIONS = 50
"""Single-motion `check_motions` calls timed for the latency figure."""


def planner_motions(robot: Robot, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, n_joints) float64 free starts and ends one RRTConnect step away, SI units."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.sample_range
    starts = np.empty((0, robot.n_joints))
    while len(starts) < n:
        q = rng.uniform(lo, hi, (4 * n, robot.n_joints))
        starts = np.concatenate([starts, q[~exact_check(robot, q.astype(np.float32)).collision]])
    starts = starts[:n]
    direction = rng.normal(size=starts.shape)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    ends = np.clip(starts + OMPL_RANGE_FRACTION * joint_box_extent(robot) * direction, lo, hi)
    return starts, ends


class _PinocchioPeer:
    """`computeCollisions` state by state, stopping at the first colliding pair."""

    def __init__(self, robot: Robot, geometry: str, package_dirs=None):
        from ..judges import PinocchioReference

        self.reference = PinocchioReference(robot, package_dirs, geometry=geometry)
        self.name = f"Pinocchio + coal, {geometry} geometry"

    def prepare(self, states: np.ndarray) -> list:
        return list(self.reference.configurations(states).T)

    def collides(self, prepared) -> bool:
        r = self.reference
        return bool(
            r._pin.computeCollisions(r.model, r.data, r.geometry, r.geometry_data, prepared, True)
        )


class _CoalPeer:
    """coal.collide on our hulls, posed by float64 forward kinematics (no URDF): the
    judges' `HullJudge`, states posed before the clock starts."""

    def __init__(self, robot: Robot):
        from ..judges import HullJudge

        self.judge = HullJudge(robot)
        self.name = "coal, our hulls (float64 kinematics)"

    def prepare(self, states: np.ndarray) -> list:
        return self.judge.poses(states)

    def collides(self, poses) -> bool:
        return self.judge.collides_posed(poses)


def _run_discrete(peer, motions: list[np.ndarray]) -> tuple[np.ndarray, float, int]:
    """(accepted (N,) bool, seconds, states checked) of discrete checking by `peer`,
    the states of all motions prepared in one call before the clock starts."""
    flat = peer.prepare(np.concatenate(motions))
    ends = np.cumsum([len(m) for m in motions])
    prepared = [flat[a:b] for a, b in zip(np.concatenate([[0], ends[:-1]]), ends, strict=True)]
    accepted = np.ones(len(motions), bool)
    checked = 0
    start = time.perf_counter()
    for i, states in enumerate(prepared):
        for s in states:
            checked += 1
            if peer.collides(s):
                accepted[i] = False
                break
    return accepted, time.perf_counter() - start, checked


def _collides_between(peer, q0, q1, intervals) -> bool:
    """The original-geometry peer finds a colliding state inside one of `intervals`
    ((t0, t1) pieces of the motion q0 -> q1) at dense samples."""
    t = np.concatenate([np.linspace(t0, t1, JUDGE_STATES) for t0, t1 in intervals])[:, None]
    return any(peer.collides(s) for s in peer.prepare(q0 + t * (q1 - q0)))


@dataclasses.dataclass(frozen=True)
class MotionsResult(BenchResult):
    """`bench_motions`'s figures: certified motions/s and latency, and each discrete peer's
    rate and false "free" count."""

    robot: str
    motions: int
    step: float
    discrete_resolution: float
    discrete_states_per_motion: float
    certified_motions_per_s: float
    single_motion_latency_ms: float
    first_call_s: float
    certified: int
    known_colliding: int
    peers: list[Any]

    def text(self) -> str:
        return _text(self.to_json())


def bench_motions(
    robot: Robot, *, motions: int = 4096, seed: int = 0, package_dirs=None
) -> MotionsResult:
    """Motions per second, certified (ours) and discrete (the peers), and verdicts."""
    q0, q1 = planner_motions(robot, motions, seed)
    start = time.perf_counter()
    check_motions(robot, q0[:1], q1[:1])  # compiles (or loads) the smallest chunk
    first_s = time.perf_counter() - start
    check_motions(robot, q0, q1)  # and the batch's sizes
    times = []
    for _ in range(2):
        start = time.perf_counter()
        ours = check_motions(robot, q0, q1)
        times.append(time.perf_counter() - start)
    latency = []
    for timed in (False, True):  # the first pass compiles (or loads) the small sizes
        for i in range(LATENCY_MOTIONS):
            start = time.perf_counter()
            check_motions(robot, q0[i : i + 1], q1[i : i + 1])
            if timed:
                latency.append(time.perf_counter() - start)
    extent = joint_box_extent(robot)
    states = discrete_motion_states(q0, q1, extent)
    peers = (
        [_CoalPeer(robot)]
        if robot.has_motor_grid
        else [_PinocchioPeer(robot, "original", package_dirs), _PinocchioPeer(robot, "ours")]
    )
    rate = motions / min(times)
    out = {
        "robot": robot.name,
        "motions": motions,
        "step": OMPL_RANGE_FRACTION * extent,
        "discrete_resolution": OMPL_RESOLUTION * extent,
        "discrete_states_per_motion": float(np.mean([len(s) for s in states])),
        "certified_motions_per_s": rate,
        "single_motion_latency_ms": float(np.median(latency) * 1e3),
        "first_call_s": first_s,
        "certified": int(ours.certified.sum()),
        "known_colliding": int(ours.colliding.sum()),
        "peers": [],
    }
    intervals = {}
    for i, t0, t1 in ours.uncertified:
        intervals.setdefault(i, []).append((t0, t1))
    for peer in peers:
        accepted, seconds, checked = _run_discrete(peer, states)
        row = {
            "peer": peer.name,
            "motions_per_s": motions / seconds,
            "states_checked": checked,
            "accepted": int(accepted.sum()),
            "ratio": rate / (motions / seconds),
            "false_free": int(np.sum(ours.certified & ~accepted)),
            "accepted_not_certified": int(np.sum(accepted & ~ours.certified)),
            "accepted_known_colliding": int(np.sum(accepted & ours.colliding)),
        }
        if "original" in peer.name or robot.has_motor_grid:
            judged = np.flatnonzero(accepted & ours.colliding)
            row["accepted_colliding_by_peer"] = int(
                sum(_collides_between(peer, q0[i], q1[i], intervals[i]) for i in judged)
            )
        out["peers"].append(row)
    return MotionsResult.from_figures(out)


def _text(res: dict) -> str:
    lines = [
        f"robot {res['robot']}: {res['motions']} planner motions (free start, an RRTConnect "
        f"step of {res['step']:.3g} in a random direction); discrete checking at OMPL's "
        f"default resolution {res['discrete_resolution']:.3g} "
        f"({res['discrete_states_per_motion']:.1f} states per motion)",
        f"  check_motions (certified), batch   {res['certified_motions_per_s']:12,.0f} motions/s",
        f"  check_motions, one motion per call  {res['single_motion_latency_ms']:12.2f} ms",
        f"  first call (compiles or loads)      {res['first_call_s']:12.2f} s",
        f"  certified free {res['certified']}, known to collide {res['known_colliding']}, "
        f"the rest uncertified",
    ]
    for p in res["peers"]:
        lines += [
            f"  discrete, {p['peer']}: {p['motions_per_s']:,.0f} motions/s "
            f"({p['states_checked']:,} states); ratio certified / discrete {p['ratio']:.2f}x",
            f"    accepted {p['accepted']}; accepted but not certified "
            f"{p['accepted_not_certified']}, of them colliding on our hulls "
            f"{p['accepted_known_colliding']}"
            + (
                f", colliding on this geometry between the checked states "
                f"{p['accepted_colliding_by_peer']}"
                if "accepted_colliding_by_peer" in p
                else ""
            ),
            f"    certified but a checked state collides (false free, must be 0): "
            f"{p['false_free']}",
        ]
    return "\n".join(lines)
