"""Independent judges for tests and benchmarks: coal on our hulls, and Pinocchio + coal.

`coal_hull` and `coal_distance` give coal's float64 signed distances between convex
point sets (the judge of every distance test). `HullJudge` is the one judge of our
geometry: coal on our hulls (`Robot.colliders`, in their link frames), posed by
float64 forward kinematics, with exactly the collider pairs `exact_check` checks;
`coal_pair_distances` is its per-arm-pair distance.

`PinocchioReference` builds Pinocchio's own model of the same URDF (its kinematics,
not ours) and a geometry model holding *our* colliders (`Robot.colliders`, as
`coal.Convex` hulls of the same points, placed on the same links), with exactly the
collider pairs `exact_check` checks, or the URDF's original geometry. `distances` and
`collisions` then run `pinocchio.computeDistances` / `computeCollisions` state by
state: the verdicts and distances that `exact_check` must reproduce, and the peer of
`dlgjk bench urdf`.

`reference_checker(robot)` is the judge of one state that planning baselines and
`bench plan` use (`plan(..., checker="discrete-reference", reference=...)`).

coal is in the `test` extra; `PinocchioReference` needs the `robots` extra (`pin`,
`example-robot-data`) and imports Pinocchio when built. Only the faces (`tools`) and
the tests import this module; the product never does.
"""

from __future__ import annotations

import functools
import itertools
import pathlib
import warnings

import jax
import numpy as np

from .checking.limits import invalid_values, wrap_continuous
from .robots.kinematics import forward_kinematics
from .robots.robot_data import example_robot_share
from .robots.types import Robot
from .robots.urdf_geometry import package_folders

try:
    import coal
except ImportError as err:  # one line naming the extra, not a bare module name
    raise ImportError(f"the judges need coal ({err}): pip install 'dlgjk_jax[test]'") from None

__all__ = [
    "coal_hull",
    "coal_distance",
    "HullJudge",
    "hull_judge",
    "coal_pair_distances",
    "PinocchioReference",
    "PinocchioOriginal",
    "reference_checker",
]
"""The public names (`dlgjk_jax.judges`), for `import *` and the API reference."""


def coal_hull(points) -> "coal.ConvexBase":
    """coal's convex hull of an (n, 3) point set, float64, metres."""
    v = coal.StdVec_Vec3s()
    v.extend(np.asarray(points, np.float64))
    return coal.Convex.convexHull(v, False, "")


def coal_distance(a, b) -> float:
    """Signed distance (m) between the convex hulls of two (n, 3) point sets by coal
    (negative: penetration depth as coal reports it)."""
    if not isinstance(a, coal.CollisionGeometry):
        a = coal_hull(a)
    if not isinstance(b, coal.CollisionGeometry):
        b = coal_hull(b)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(a, coal.Transform3s(), b, coal.Transform3s(), req, res)


class HullJudge:
    """coal on our hulls, posed by float64 forward kinematics: independent of our GJK
    and our float32 kinematics, not of our geometry (the judge of robots without a
    URDF, such as `four_arm`)."""

    name = "coal on our hulls, float64 kinematics"

    def __init__(self, robot: Robot):
        self.robot = robot
        self.hulls = [coal_hull(c.points) for c in robot.colliders]  # link frames
        self.links = [c.link for c in robot.colliders]
        self.pairs = [robot.collider_pairs(a, b) for a, b in robot.pairs]
        """Per arm pair of `robot.pairs`: its collider index pairs."""

    def poses(self, states: np.ndarray) -> list[list]:
        """Per state of (S, n_joints), each collider's `coal.Transform3s` (float64
        forward kinematics, whatever the process's default precision)."""
        with jax.enable_x64(True):
            frames = np.asarray(forward_kinematics(self.robot, np.asarray(states, np.float64)))
        tf = coal.Transform3s
        return [[tf(f[k][:3, :3].copy(), f[k][:3, 3].copy()) for k in self.links] for f in frames]

    def pair_distances(self, q) -> np.ndarray:
        """(n_pairs,) coal's minimum signed distance (m) per arm pair at one state."""
        distances = iter(self.collider_pair_distances(q))
        return np.array([min(next(distances) for _ in pairs) for pairs in self.pairs])

    def collider_pair_distances(self, q) -> np.ndarray:
        """(K,) coal's signed distance (m) of every checked collider pair at one state,
        in `robot.pairs` order, each arm pair's `collider_pairs` order."""
        poses = self.poses(np.asarray(q, np.float64)[None])[0]
        hulls = self.hulls
        out = []
        for pairs in self.pairs:
            for i, j in pairs:
                req, res = coal.DistanceRequest(), coal.DistanceResult()
                out.append(coal.distance(hulls[i], poses[i], hulls[j], poses[j], req, res))
        return np.array(out)

    def collides_posed(self, poses) -> bool:
        """True if some checked collider pair overlaps or touches (coal `collide`,
        stopping at the first) at one state's `poses`."""
        req, hulls = coal.CollisionRequest(), self.hulls
        for pairs in self.pairs:
            for i, j in pairs:
                if coal.collide(
                    hulls[i], poses[i], hulls[j], poses[j], req, coal.CollisionResult()
                ):
                    return True
        return False

    def collides(self, q) -> bool:
        """True if some checked collider pair of the (n_joints,) state q overlaps or
        touches, or q is invalid (NaN, infinite, outside the limits)."""
        q = wrap_continuous(self.robot, np.asarray(q, np.float64))
        if invalid_values(self.robot, q).any():
            return True
        return self.collides_posed(self.poses(q[None])[0])


@functools.lru_cache(maxsize=8)
def hull_judge(robot: Robot) -> HullJudge:
    """The `HullJudge` of a robot, built once (its hulls take a moment)."""
    return HullJudge(robot)


def coal_pair_distances(robot: Robot, q) -> np.ndarray:
    """(n_pairs,) coal's minimum signed distance per arm pair of `robot.pairs`, the
    colliders posed by float64 forward kinematics of one (n_joints,) state."""
    return hull_judge(robot).pair_distances(q)


class PinocchioReference:
    """Pinocchio's model of a URDF robot with the robot's own colliders and pairs."""

    def __init__(self, robot: Robot, package_dirs=None, *, geometry: str = "ours", srdf=None):
        """
        Args:
          robot: a robot from `robot_from_urdf` (its `source` is the URDF).
          package_dirs: folders for `package://` meshes (`geometry="original"` or
            `"whole"`; the installed example-robot-data is always added).
          geometry: `"ours"`: our hulls (`Robot.colliders`) on their links, exactly
            our collider pairs; `"original"`: the URDF's own collision geometry as
            Pinocchio builds it (boxes, cylinders, spheres, triangle meshes), every
            pair of elements on the link pairs we check; `"whole"`: that geometry
            with the pairs chosen by Pinocchio's own joint tree, not ours: every pair
            of elements on different joints that are not parent and child, minus
            `srdf`'s (`pinocchio.removeCollisionPairs`). Its `pair_owner` is all 0:
            one group.
          srdf: the SRDF file of `geometry="whole"` (None: none).
        """
        import pinocchio as pin

        self._pin = pin
        self.robot = robot
        self.model = pin.buildModelFromUrdf(robot.source)
        if geometry == "ours":
            self.geometry, self.pair_owner = self._our_geometry()
        elif geometry == "original":
            self.geometry, self.pair_owner = self._original_geometry(package_dirs)
        elif geometry == "whole":
            self.geometry, self.pair_owner = self._whole_geometry(package_dirs, srdf)
        else:
            raise ValueError(f"geometry must be 'ours', 'original' or 'whole', got {geometry!r}")
        self.data = self.model.createData()
        self.rebuild_geometry_data()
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

    def rebuild_geometry_data(self) -> None:
        """A new `geometry_data` for `geometry` (after objects or pairs were added), with
        coal's cached GJK guess off in every request. Pinocchio turns it on: each query
        then starts from the previous state's answer, and within about 10 µm of contact
        a verdict on the original geometry depended on the states judged before (Baxter:
        3 of 336 uniform and bisected states). Off, each state's verdict there is its
        own (tests/test_pinocchio_robots.py). On our hulls coal also carries a support
        vertex hint from query to query, which this does not reset."""
        self.geometry_data = self._pin.GeometryData(self.geometry)
        self.__dict__.pop("peer_data", None)  # made again, for the new geometry, when used
        data = self.geometry_data
        with warnings.catch_warnings():  # Pinocchio sets the deprecated flag; only it undoes it
            warnings.simplefilter("ignore", DeprecationWarning)
            for request in [*data.collisionRequests, *data.distanceRequests]:
                request.enable_cached_gjk_guess = False

    def _our_geometry(self):
        """(GeometryModel of our hulls, (K,) arm pair index of each collision pair)."""
        pin, robot = self._pin, self.robot
        geometry = pin.GeometryModel()
        ids = []
        for c in robot.colliders:
            joint, frame_id, placement = self._placement(c.link)
            obj = pin.GeometryObject(
                f"{c.arm}/{c.name}", joint, frame_id, placement, coal_hull(c.points)
            )
            ids.append(geometry.addGeometryObject(obj))
        owner = []
        for p, (arm_a, arm_b) in enumerate(robot.pairs):
            for i, j in robot.collider_pairs(arm_a, arm_b):
                geometry.addCollisionPair(pin.CollisionPair(ids[i], ids[j]))
                owner.append(p)
        return geometry, np.array(owner)

    def _original_geometry(self, package_dirs):
        """(the URDF's GeometryModel, (K,) arm pair index of each collision pair): a
        pair of elements for every link pair that one of our collider pairs joins."""
        robot = self.robot
        geometry = self._urdf_geometry(package_dirs)
        link_of = [self.model.frames[o.parentFrame].name for o in geometry.geometryObjects]
        link_of += self._add_scene_objects(geometry)
        owner_of = {}
        for p, (arm_a, arm_b) in enumerate(robot.pairs):
            for i, j in robot.collider_pairs(arm_a, arm_b):
                a, b = (robot.links[robot.colliders[k].link].name for k in (i, j))
                owner_of.setdefault(frozenset((a, b)), p)
        owner = []
        for i, j in itertools.combinations(range(len(link_of)), 2):
            key = frozenset((link_of[i], link_of[j]))
            if len(key) == 2 and key in owner_of:
                geometry.addCollisionPair(self._pin.CollisionPair(i, j))
                owner.append(owner_of[key])
        return geometry, np.array(owner)

    def _placement(self, k: int):
        """(parent joint, parent frame, placement) in Pinocchio's model of our link k:
        its own frame, or, for a scene's link (not in the URDF), its origin composed
        onto the nearest ancestor Pinocchio has (the universe for an obstacle)."""
        pin, model, pose = self._pin, self.model, np.eye(4)
        while k >= 0:
            link = self.robot.links[k]
            frame_id = model.getFrameId(link.name)
            if frame_id < model.nframes:
                frame = model.frames[frame_id]
                return frame.parentJoint, frame_id, frame.placement * pin.SE3(pose)
            if link.joint >= 0:
                raise ValueError(f"Pinocchio has no frame {link.name!r}")
            pose = link.origin @ pose
            k = link.parent
        return 0, 0, pin.SE3(pose)

    def _add_scene_objects(self, geometry) -> list[str]:
        """Adds the colliders of a scene's links (obstacles, attached objects: not in
        the URDF) to the URDF's geometry as coal hulls of our points; their link names."""
        names = []
        for c in self.robot.colliders:
            link = self.robot.links[c.link].name
            if self.model.getFrameId(link) < self.model.nframes:
                continue
            joint, frame_id, placement = self._placement(c.link)
            geometry.addGeometryObject(
                self._pin.GeometryObject(link, joint, frame_id, placement, coal_hull(c.points))
            )
            names.append(link)
        return names

    def _whole_geometry(self, package_dirs, srdf):
        """(the URDF's GeometryModel with the whole robot's pairs by Pinocchio's joint
        tree, (K,) zeros): elements on different joints, not parent and child (MoveIt's
        adjacent links; fixed joints merge links into one joint), minus the SRDF's."""
        pin, model = self._pin, self.model
        geometry = self._urdf_geometry(package_dirs)
        joint = [o.parentJoint for o in geometry.geometryObjects]
        for i, j in itertools.combinations(range(len(joint)), 2):
            a, b = joint[i], joint[j]
            if a != b and model.parents[a] != b and model.parents[b] != a:
                geometry.addCollisionPair(pin.CollisionPair(i, j))
        if srdf is not None:
            pin.removeCollisionPairs(model, geometry, str(srdf))
        return geometry, np.zeros(len(geometry.collisionPairs), int)

    def _urdf_geometry(self, package_dirs):
        """The URDF's collision GeometryModel as Pinocchio builds it, without pairs;
        meshes resolved as `robot_from_urdf` resolves them."""

        pin, robot = self._pin, self.robot
        folders = package_folders(package_dirs)
        if isinstance(folders, dict):  # {package: its folder}: Pinocchio wants the parent
            folders = [f.parent for f in folders.values()]
        # relative mesh paths: against the URDF's folder first, as robot_from_urdf reads them
        dirs = [str(pathlib.Path(robot.source).resolve().parent)]
        dirs += [str(d) for d in folders]
        try:
            dirs.append(str(example_robot_share()))
        except ImportError:
            pass
        try:
            geometry = pin.buildGeomFromUrdf(
                self.model, robot.source, pin.COLLISION, package_dirs=dirs
            )
        except (RuntimeError, ValueError, OSError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ValueError(
                f"{robot.source}: Pinocchio cannot read its collision geometry ({first}); "
                f"searched {dirs}; give the mesh folders with --package-dir"
            ) from err
        return geometry

    def pin_configuration(self, q: np.ndarray) -> np.ndarray:
        """(nq,) Pinocchio configuration for our (n_joints,) q (others at neutral)."""
        out = self._pin.neutral(self.model)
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
            self._pin.computeDistances(
                self.model, self.data, self.geometry, self.geometry_data, self.pin_configuration(qs)
            )
            out[s] = [r.min_distance for r in self.geometry_data.distanceResults]
        return out

    def collisions(self, q: np.ndarray) -> np.ndarray:
        """(S, n_pairs) bool per arm pair from `computeCollisions` (all pairs tested)."""
        out = np.zeros((len(q), len(self.robot.pairs)), bool)
        for s, qs in enumerate(q):
            self._collide(qs, stop_at_first=False)
            hit = np.array([r.isCollision() for r in self.geometry_data.collisionResults])
            np.logical_or.at(out[s], self.pair_owner, hit)
        return out

    def collides_any(self, q: np.ndarray) -> np.ndarray:
        """(S,) bool: some tested pair collides at each of the (S, n_joints) states q,
        from `computeCollisions` stopping at a state's first colliding pair (the same
        verdict as `collisions(q).any(1)`, without testing or reading every pair)."""
        return np.array([self._collide(qs, stop_at_first=True) for qs in q], bool).reshape(len(q))

    def _collide(self, q: np.ndarray, *, stop_at_first: bool) -> bool:
        """`computeCollisions` at one (n_joints,) state: True if some pair collides."""
        return self._pin.computeCollisions(
            self.model,
            self.data,
            self.geometry,
            self.geometry_data,
            self.pin_configuration(q),
            stop_at_first,
        )

    def configurations(self, q: np.ndarray) -> np.ndarray:
        """(nq, S) Pinocchio configurations for our (S, n_joints) states (column-major
        batch, as `computeCollisionsInParallel` takes it)."""
        return np.stack([self.pin_configuration(x) for x in q], 1)

    @functools.cached_property
    def peer_data(self):
        """A `GeometryData` with Pinocchio's own defaults (coal's cached GJK guess on),
        for timing the peer as its users run it; the judge's calls use `geometry_data`."""
        return self._pin.GeometryData(self.geometry)

    def distance_loop(self, configurations: np.ndarray) -> None:
        """`computeDistances` for each column of (nq, S) configurations; results are
        left in `peer_data` (the peer's fastest use from Python)."""
        for x in configurations.T:
            self._pin.computeDistances(self.model, self.data, self.geometry, self.peer_data, x)

    def collision_loop(self, configurations: np.ndarray) -> None:
        """`computeCollisions` (every pair tested) for each column of (nq, S)."""
        for x in configurations.T:
            self._pin.computeCollisions(
                self.model, self.data, self.geometry, self.peer_data, x, False
            )

    def collisions_parallel(self, configurations: np.ndarray, threads: int) -> np.ndarray:
        """(S,) bool, any pair colliding, from `computeCollisionsInParallel` over a
        `GeometryPool` of `threads` (C++ threads; stops at a state's first collision)."""
        if getattr(self, "_pool_threads", None) != threads:
            self._pool = self._pin.GeometryPool(self.model, self.geometry, threads)
            self._pool_threads = threads
        return np.asarray(
            self._pin.computeCollisionsInParallel(threads, self._pool, configurations, True, False)
        )


class PinocchioOriginal:
    """Pinocchio + coal's collision verdict on the URDF's original geometry."""

    name = "Pinocchio + coal, the URDF's original collision geometry"

    def __init__(self, robot: Robot, package_dirs=None):
        self.robot = robot
        self.reference = PinocchioReference(robot, package_dirs, geometry="original")

    def collides(self, q: np.ndarray) -> bool:
        """True if some checked element pair collides at the (n_joints,) state q, or q
        is invalid."""
        q = wrap_continuous(self.robot, np.asarray(q, np.float64))
        if invalid_values(self.robot, q).any():
            return True
        return bool(self.reference.collides_any(q[None])[0])


def reference_checker(robot: Robot, package_dirs=None) -> HullJudge | PinocchioOriginal:
    """The independent judge of one state of `robot` (`.collides(q)`, `.name`):
    Pinocchio + coal on the URDF's original geometry for a URDF robot, else coal on
    our hulls (float64 kinematics)."""
    if not robot.has_motor_grid and robot.source:
        return PinocchioOriginal(robot, package_dirs)
    return HullJudge(robot)
