"""Reference state checkers for planning, independent of the package's GJK.

For a URDF robot, `reference_checker` judges a state with Pinocchio + coal on the
URDF's ORIGINAL collision geometry (`testing.PinocchioReference(robot,
geometry="original")`: boxes, cylinders, spheres, meshes; every element pair on the
link pairs we check). This is what a user would run without this package.

A robot from TOML (`four_arm`) has no URDF: its reference is coal on OUR hulls
(`Robot.colliders`) posed by float64 forward kinematics (`HullReference`, the
per-state form of `testing.coal_pair_distances`): independent of our GJK and our
float32 kinematics, not of our geometry.

Both need the `test` extra (coal; Pinocchio and example-robot-data for URDF robots).
"""

from __future__ import annotations

import jax
import numpy as np

from ..checking.limits import invalid_values, wrap_continuous
from ..robots.kinematics import forward_kinematics
from ..robots.types import Robot


class HullReference:
    """coal's collision verdict on our hulls, posed by float64 kinematics."""

    def __init__(self, robot: Robot):
        import coal

        from ..testing import coal_hull

        self._coal = coal
        self.robot = robot
        self._hulls = [coal_hull(c.points) for c in robot.colliders]  # link frames
        self._links = [c.link for c in robot.colliders]
        self._pairs = [ij for a, b in robot.pairs for ij in robot.collider_pairs(a, b)]

    def collides(self, q: np.ndarray) -> bool:
        """True if some checked collider pair of the (n_joints,) state q overlaps or
        touches (coal `collide`), or q is invalid."""
        coal = self._coal
        q = wrap_continuous(self.robot, np.asarray(q, np.float64))
        if invalid_values(self.robot, q).any():
            return True
        with jax.enable_x64(True):
            frames = np.asarray(forward_kinematics(self.robot, q))
        poses = [coal.Transform3s(frames[k][:3, :3], frames[k][:3, 3]) for k in self._links]
        for i, j in self._pairs:
            req, res = coal.CollisionRequest(), coal.CollisionResult()
            if coal.collide(self._hulls[i], poses[i], self._hulls[j], poses[j], req, res):
                return True
        return False


class PinocchioOriginal:
    """Pinocchio + coal's collision verdict on the URDF's original geometry."""

    def __init__(self, robot: Robot, package_dirs=None):
        from ..testing import PinocchioReference

        self.robot = robot
        self.reference = PinocchioReference(robot, package_dirs, geometry="original")

    def collides(self, q: np.ndarray) -> bool:
        """True if some checked element pair collides at the (n_joints,) state q, or q
        is invalid."""
        q = wrap_continuous(self.robot, np.asarray(q, np.float64))
        if invalid_values(self.robot, q).any():
            return True
        return bool(self.reference.collisions(q[None])[0].any())


def reference_checker(robot: Robot, package_dirs=None) -> HullReference | PinocchioOriginal:
    """The independent judge of `robot`: Pinocchio + coal on the URDF's original
    geometry for a URDF robot, else coal on our hulls (float64 kinematics)."""
    if not robot.has_motor_grid and robot.source:
        return PinocchioOriginal(robot, package_dirs)
    return HullReference(robot)


def reference_name(checker) -> str:
    """One line naming what the reference judges."""
    if isinstance(checker, PinocchioOriginal):
        return "Pinocchio + coal, the URDF's original collision geometry"
    return "coal on our hulls, float64 kinematics (no URDF)"
