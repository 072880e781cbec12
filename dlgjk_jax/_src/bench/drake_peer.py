"""Drake's `SceneGraphCollisionChecker` on a URDF robot, as `dlgjk bench peers` runs it.

The robot's URDF is parsed by Drake (`RobotDiagramBuilder`, its root link welded to the
world, `package://` resolved from the folders the robot's meshes came from). Drake
reads no COLLADA: each `.dae` mesh is converted once to an `.obj` beside a copy of the
URDF in a temporary folder (trimesh, vertices as written), so Drake collides the same
meshes. Joints Drake has and the robot's q lacks stay at 0. Every body pair the robot
does not check (joined links, an SRDF's disabled pairs, links outside the robot's
groups) is filtered in Drake (`SetCollisionFilteredBetween`), so Drake checks the same
link pairs, on the URDF's original geometry.

`DrakeChecker.configs_free` is `CheckConfigsCollisionFree` (parallel, OpenMP) and
`edges_free` is `CheckEdgesCollisionFree` at `edge_step_size`.
"""

from __future__ import annotations

import pathlib
import re
import tempfile

import numpy as np

from ..robots.robot_data import example_robot_share
from ..robots.types import Robot
from ..robots.urdf_geometry import resolve_mesh


class DrakeChecker:
    """Drake's collision checker of `robot`'s URDF (`robot.source`)."""

    def __init__(self, robot: Robot, edge_step_size: float, package_dirs=None):
        from pydrake.planning import (
            CollisionCheckerParams,
            RobotDiagramBuilder,
            SceneGraphCollisionChecker,
        )

        self._folder = tempfile.TemporaryDirectory(prefix="dlgjk-drake-")
        folder = pathlib.Path(self._folder.name)
        urdf = folder / "robot.urdf"
        urdf.write_text(_drake_urdf(pathlib.Path(robot.source), package_dirs, folder))
        builder = RobotDiagramBuilder(time_step=0.0)
        models = builder.parser().AddModels(str(urdf))
        plant = builder.plant()
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(robot.links[0].name))
        diagram = builder.Build()
        params = CollisionCheckerParams()
        params.model = diagram
        params.robot_model_instances = models
        params.edge_step_size = edge_step_size
        params.env_collision_padding = params.self_collision_padding = 0.0
        self.checker = SceneGraphCollisionChecker(params)
        plant = diagram.plant()
        _filter_unchecked(self.checker, plant, models, robot)
        self.n_positions = plant.num_positions()
        self.index = np.array(
            [plant.GetJointByName(n).position_start() for n in robot.joint_names], int
        )

    def positions(self, q) -> list[np.ndarray]:
        """Drake's position vectors of (B, n_joints) q."""
        out = np.zeros((len(q), self.n_positions))
        out[:, self.index] = q
        return list(out)

    def configs_free(self, q) -> np.ndarray:
        """(B,) bool, `CheckConfigsCollisionFree`, parallel."""
        return np.asarray(self.checker.CheckConfigsCollisionFree(self.positions(q)), bool)

    def edges_free(self, q0, q1) -> np.ndarray:
        """(N,) bool, `CheckEdgesCollisionFree` of the motions q0[i] -> q1[i], parallel."""
        edges = list(zip(self.positions(q0), self.positions(q1), strict=True))
        return np.asarray(self.checker.CheckEdgesCollisionFree(edges), bool)


def _filter_unchecked(checker, plant, models, robot: Robot) -> None:
    """Filters in Drake every body pair of `models` with no collider pair `robot` checks."""
    checked = set()
    for a, b in robot.pairs:
        for i, j in robot.collider_pairs(a, b):
            names = (robot.links[robot.colliders[i].link].name,
                     robot.links[robot.colliders[j].link].name)  # fmt: skip
            checked.add(frozenset(names))
    bodies = [plant.get_body(k) for m in models for k in plant.GetBodyIndices(m)]
    for x, body in enumerate(bodies):
        for other in bodies[x + 1 :]:
            if frozenset((body.name(), other.name())) not in checked:
                checker.SetCollisionFilteredBetween(body.index(), other.index(), True)


def _drake_urdf(path: pathlib.Path, package_dirs, out: pathlib.Path) -> str:
    """The URDF's text with every mesh as an absolute path Drake reads (`.dae` as a
    converted `.obj` in `out`)."""
    import trimesh

    dirs = list(package_dirs or [])
    try:
        dirs.append(example_robot_share())
    except ImportError:
        pass
    converted: dict[str, str] = {}

    def replace(match):
        name = match.group(1)
        if name not in converted:
            file = resolve_mesh(name, path.parent, dirs, str(path))
            if file.suffix.lower() == ".dae":
                target = out / f"mesh{len(converted)}.obj"
                mesh = trimesh.load(str(file), force="mesh", process=False)
                mesh.export(str(target))
                file = target
            converted[name] = str(file.resolve())
        return f'filename="{converted[name]}"'

    return re.sub(r'filename="([^"]+)"', replace, path.read_text())
