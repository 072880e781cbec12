"""Pinocchio + coal as an independent reference for URDF robots (tests and benchmarks).

`PinocchioReference` builds Pinocchio's own model of the same URDF (its kinematics,
not ours) and a geometry model holding *our* colliders (`Robot.colliders`, as
`coal.Convex` hulls of the same points, placed on the same links), with exactly the
collider pairs `exact_check` checks. `distances` and `collisions` then run
`pinocchio.computeDistances` / `computeCollisions` state by state: the verdicts and
distances that `exact_check` must reproduce, and the peer of `dlgjk bench urdf`.

Needs the optional `robots` extra (`pin`, `example-robot-data`); importing this module
without it raises ImportError.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from .robot import Robot


class PinocchioReference:
    """Pinocchio's model of a URDF robot with the robot's own colliders and pairs."""

    def __init__(self, robot: Robot, package_dirs=()):
        """
        Args:
          robot: a robot from `robot_from_urdf` (its `source` is the URDF).
          package_dirs: folders for `package://` meshes (Pinocchio reads the URDF
            visuals/collisions too, though only our colliders are used).
        """
        self.robot = robot
        self.model = pin.buildModelFromUrdf(robot.source)
        self.geometry = pin.GeometryModel()
        ids = []
        for c in robot.colliders:
            frame_id = self.model.getFrameId(robot.links[c.link].name)
            if frame_id >= self.model.nframes:
                raise ValueError(f"Pinocchio has no frame {robot.links[c.link].name!r}")
            frame = self.model.frames[frame_id]
            points = coal.StdVec_Vec3s()
            points.extend(np.asarray(c.points, np.float64))
            shape = coal.Convex.convexHull(points, False, "")
            obj = pin.GeometryObject(
                f"{c.arm}/{c.name}", frame.parentJoint, frame_id, frame.placement, shape
            )
            ids.append(self.geometry.addGeometryObject(obj))
        self.pair_owner = []
        for p, (arm_a, arm_b) in enumerate(robot.pairs):
            for i, j in robot.collider_pairs(arm_a, arm_b):
                self.geometry.addCollisionPair(pin.CollisionPair(ids[i], ids[j]))
                self.pair_owner.append(p)
        self.pair_owner = np.array(self.pair_owner)
        self.data = self.model.createData()
        self.geometry_data = pin.GeometryData(self.geometry)
        self._slots = []  # (our joint index, scale, offset, pinocchio idx_q, nq)
        for k, name in enumerate(robot.joint_names):
            jid = self.model.getJointId(name)
            if jid >= self.model.njoints:
                raise ValueError(f"Pinocchio has no joint {name!r}")
            joint = self.model.joints[jid]
            self._slots.append((k, 1.0, 0.0, joint.idx_q, joint.nq))
        for link in robot.links:  # mimic joints are joints of their own in Pinocchio
            if link.joint < 0 or self.model.getFrameId(link.name) >= self.model.nframes:
                continue
            joint_id = self.model.frames[self.model.getFrameId(link.name)].parentJoint
            if self.model.names[joint_id] not in robot.joint_names:
                joint = self.model.joints[joint_id]
                self._slots.append((link.joint, link.scale, link.offset, joint.idx_q, joint.nq))

    def pin_configuration(self, q: np.ndarray) -> np.ndarray:
        """(nq,) Pinocchio configuration for our (n_joints,) q (others at neutral)."""
        out = pin.neutral(self.model)
        for k, scale, offset, idx, nq in self._slots:
            value = scale * q[k] + offset
            if nq == 1:
                out[idx] = value
            else:  # continuous joint: (cos, sin)
                out[idx], out[idx + 1] = np.cos(value), np.sin(value)
        return out

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(S, K) coal distances of every checked collider pair, metres (< 0: overlap
        depth as coal reports it), for (S, n_joints) states."""
        out = np.empty((len(q), len(self.pair_owner)))
        for s, qs in enumerate(q):
            pin.computeDistances(
                self.model, self.data, self.geometry, self.geometry_data, self.pin_configuration(qs)
            )
            out[s] = [r.min_distance for r in self.geometry_data.distanceResults]
        return out

    def collisions(self, q: np.ndarray) -> np.ndarray:
        """(S, n_pairs) bool per arm pair from `computeCollisions` (all pairs tested)."""
        out = np.zeros((len(q), len(self.robot.pairs)), bool)
        for s, qs in enumerate(q):
            pin.computeCollisions(
                self.model,
                self.data,
                self.geometry,
                self.geometry_data,
                self.pin_configuration(qs),
                False,
            )
            hit = np.array([r.isCollision() for r in self.geometry_data.collisionResults])
            np.logical_or.at(out[s], self.pair_owner, hit)
        return out

    def configurations(self, q: np.ndarray) -> np.ndarray:
        """(nq, S) Pinocchio configurations for our (S, n_joints) states (column-major
        batch, as `computeCollisionsInParallel` takes it)."""
        return np.stack([self.pin_configuration(x) for x in q], 1)

    def distance_loop(self, configurations: np.ndarray) -> None:
        """`computeDistances` for each column of (nq, S) configurations; results are
        left in `geometry_data` (the peer's fastest use from Python)."""
        for x in configurations.T:
            pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data, x)

    def collision_loop(self, configurations: np.ndarray) -> None:
        """`computeCollisions` (every pair tested) for each column of (nq, S)."""
        for x in configurations.T:
            pin.computeCollisions(
                self.model, self.data, self.geometry, self.geometry_data, x, False
            )

    def collisions_parallel(self, configurations: np.ndarray, threads: int) -> np.ndarray:
        """(S,) bool, any pair colliding, from `computeCollisionsInParallel` over a
        `GeometryPool` of `threads` (C++ threads; stops at a state's first collision)."""
        if getattr(self, "_pool_threads", None) != threads:
            self._pool = pin.GeometryPool(self.model, self.geometry, threads)
            self._pool_threads = threads
        return np.asarray(
            pin.computeCollisionsInParallel(threads, self._pool, configurations, True, False)
        )
