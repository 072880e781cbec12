"""`load_robot` as users call it (`dlgjk_jax.load_robot`, every command's `--robot`):
the robot as `robots.io.load_robot` reads it, then, for a URDF robot, the load-time
survey of collider pairs that collide in every sampled state
(`pair_survey.warn_always_colliding`: one warning, with the native kernel)."""

from __future__ import annotations

import pathlib

from ..robots import io
from ..robots.scene import Scene, with_scene
from ..robots.types import Robot
from .pair_survey import warn_always_colliding
from .scene_files import read_scene


def load_robot(
    name_or_path: str | pathlib.Path, *, scene: Scene | str | pathlib.Path | None = None,
    **urdf_options,
) -> Robot:  # fmt: skip
    """Read and validate a robot description: `robots.io.load_robot` (a shipped name,
    a `.toml` or `.urdf` path, or `"example:NAME"`; `**urdf_options` as
    `dlgjk_jax.robot_from_urdf` takes them), with a scene's obstacles and attached
    objects (`scene`: a `Scene` or a scene file, `scene_files.read_scene`;
    `robots.scene.with_scene`), then, for a URDF robot, one `AlwaysCollidingWarning`
    naming the collider pairs that collide in every one of `pair_survey.LOAD_STATES`
    sampled states (with the native kernel).

    Returns:
      The `Robot`, in SI units.

    Raises:
      RobotFileError, KeyError, ImportError: as `robots.io.load_robot`, or a bad scene.
    """
    robot = io.load_robot(name_or_path, **urdf_options)
    if scene is not None:
        robot = with_scene(robot, scene if isinstance(scene, Scene) else read_scene(scene))
    if not robot.has_motor_grid:
        warn_always_colliding(robot)
    return robot
