"""What every benchmark shares: best-of timing, latencies, the robot's collider pairs
posed at sampled states, and the verdict tolerance of comparisons with a peer."""

from __future__ import annotations

import time

import jax
import numpy as np

from ..checking import colliders, exact
from ..geometry.gjk_distance import RELATIVE_GAP_EPS
from ..robots.kinematics import forward_kinematics
from ..robots.types import Robot

VERDICT_TOLERANCE_M = 1e-4
"""`bench urdf` and the Pinocchio tests: verdicts may differ only where the reference
distance is within this of zero (float32 poses and GJK tolerance; checking/motions.py's
DISTANCE_ABSOLUTE_ERROR)."""


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return min(times)


def latency_us(fn, qs) -> float:
    """Median latency (us) of `fn(q)` over single states `qs`, after two warm-up calls."""
    for x in qs[:2]:
        jax.block_until_ready(fn(x))
    lat = []
    for x in qs:
        start = time.perf_counter()
        jax.block_until_ready(fn(x))
        lat.append(time.perf_counter() - start)
    return float(np.median(lat) * 1e6)


def posed_pairs(robot: Robot, q: np.ndarray, pair):
    """World-frame vertex arrays of every collider pair of `pair` at each state."""
    frames = np.asarray(forward_kinematics(robot, q.astype(np.float64)))
    tables = colliders.collider_tables(robot)
    arm_a, arm_b = pair
    checked = robot.collider_pairs(arm_a, arm_b)
    pa, pb, poses = [], [], []
    for s in range(len(q)):
        for i, j in checked:
            ti = frames[s, tables["link"][i]]
            tj = frames[s, tables["link"][j]]
            pa.append(tables["points"][i] @ ti[:3, :3].T + ti[:3, 3])
            pb.append(tables["points"][j] @ tj[:3, :3].T + tj[:3, 3])
            poses.append((i, ti, j, tj))
    return np.array(pa), np.array(pb), poses


def gjk_tolerance(distance) -> np.ndarray:
    """Distance error GJK's float32 stopping rule allows (m): its relative gap
    criterion times the distance, plus float32 rounding of metre-scale supports."""
    rel = RELATIVE_GAP_EPS * float(np.finfo(np.float32).eps)
    return rel * np.abs(np.asarray(distance, np.float64)) + exact.free_tolerance(np.float32)
