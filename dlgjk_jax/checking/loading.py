"""`load_robot` as users call it (`dlgjk_jax.load_robot`, every command's `--robot`):
the robot as `robots.io.load_robot` reads it, then, for a URDF robot, the load-time
survey of collider pairs that collide in every sampled state
(`pair_survey.warn_always_colliding`: one warning, with the native kernel)."""

from __future__ import annotations

import pathlib

from ..robots import io
from ..robots.types import Robot
from .pair_survey import warn_always_colliding


def load_robot(name_or_path: str | pathlib.Path, **urdf_options) -> Robot:
    """Read and validate a robot description: `robots.io.load_robot` (a shipped name,
    a `.toml` or `.urdf` path, or `"example:NAME"`; `**urdf_options` as
    `dlgjk_jax.robot_from_urdf` takes them), then, for a URDF robot, one
    `AlwaysCollidingWarning` naming the collider pairs that collide in every one of
    `pair_survey.LOAD_STATES` sampled states (with the native kernel).

    Returns:
      The `Robot`, in SI units.

    Raises:
      RobotFileError, KeyError, ImportError: as `robots.io.load_robot`.
    """
    robot = io.load_robot(name_or_path, **urdf_options)
    if not robot.has_motor_grid:
        warn_always_colliding(robot)
    return robot
