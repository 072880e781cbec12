"""coal, the C++ peer, on our own hulls: built once, timed as its users run it (through
Pinocchio's `GeometryModel` and `computeDistances`, or `coal.distance` per pair)."""

from __future__ import annotations

import time

import numpy as np

from ..robots.types import Robot
from .timing import posed_pairs


def coal_shapes(robot: Robot):
    """coal convex hulls of the robot's colliders (built once), or None without coal."""
    try:
        import coal
    except ImportError:
        return None
    hulls = []
    for c in robot.colliders:
        v = coal.StdVec_Vec3s()
        for p in c.points:
            v.append(p)
        hulls.append(coal.Convex.convexHull(v, False, ""))
    return coal, hulls


def coal_calls(shapes, poses) -> list:
    """coal.distance arguments (hull, transform, hull, transform) for `posed_pairs` poses."""
    coal, hulls = shapes
    return [
        (
            hulls[i],
            coal.Transform3s(ti[:3, :3].copy(), ti[:3, 3].copy()),
            hulls[j],
            coal.Transform3s(tj[:3, :3].copy(), tj[:3, 3].copy()),
        )
        for i, ti, j, tj in poses
    ]


def coal_seconds_per_state(robot: Robot, pair, q: np.ndarray, shapes) -> float:
    """Seconds per state of coal.distance on every collider pair of `pair` (Python loop,
    hulls built once, transforms prepared outside the timer)."""
    coal = shapes[0]
    calls = coal_calls(shapes, posed_pairs(robot, q, pair)[2])
    req = coal.DistanceRequest()
    start = time.perf_counter()
    for ha, ta, hb, tb in calls:
        coal.distance(ha, ta, hb, tb, req, coal.DistanceResult())
    return (time.perf_counter() - start) / len(q)


def coal_model_rate(robot: Robot, poses, per_state: int) -> float | None:
    """coal queries/s as Pinocchio users run them: the collider hulls in one
    `GeometryModel` with every collider pair of the benchmarked arm pair, placed at
    each state (`oMg`) and measured by one `computeDistances` (coal's C++ loop over
    the pairs) per state; None without Pinocchio."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    shapes = coal_shapes(robot)
    geometry = pin.GeometryModel()
    for k, hull in enumerate(shapes[1]):
        geometry.addGeometryObject(pin.GeometryObject(f"c{k}", 0, 0, pin.SE3.Identity(), hull))
    for i, j in {(i, j) for i, _, j, _ in poses}:
        geometry.addCollisionPair(pin.CollisionPair(int(i), int(j)))
    data = pin.GeometryData(geometry)
    states = [poses[s : s + per_state] for s in range(0, len(poses), per_state)]
    placements = [  # per state: the pose of every collider it holds
        [(int(i), pin.SE3(ti[:3, :3], ti[:3, 3])) for i, ti, _, _ in chunk]
        + [(int(j), pin.SE3(tj[:3, :3], tj[:3, 3])) for _, _, j, tj in chunk]
        for chunk in states
    ]
    start = time.perf_counter()
    for placed in placements:
        for k, placement in placed:
            data.oMg[k] = placement
        pin.computeDistances(geometry, data)
    return len(poses) / (time.perf_counter() - start)
