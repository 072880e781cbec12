"""`load_robot`: one entry for every robot source, dispatching to its reader.

Readers import the types, never this module, so there is no import cycle (after
MJX's `io.py` beside its `types.py`).
"""

from __future__ import annotations

import pathlib
import tomllib

from .toml_reader import robot_from_dict
from .types import Robot, RobotFileError

MJCF_SUFFIXES = (".xml", ".mjcf")
"""File suffixes `load_robot` reads as MJCF (`mjcf_reader`)."""
ROBOTS_DIR = pathlib.Path(__file__).parent
"""The shipped robot description files (`four_arm.toml`)."""


def load_robot(name_or_path: str | pathlib.Path, **urdf_options) -> Robot:
    """Read and validate a robot description.

    Args:
      name_or_path: a shipped robot's name (`"four_arm"`), a path to a `.toml` file,
        a `.urdf` file or an MJCF file (`.xml`, `.mjcf`), `"example:NAME"` for a robot
        of example-robot-data (`dlgjk_jax._src.robots.examples.EXAMPLE_ROBOTS`), or
        `"robosuite:NAME"` for one of robosuite's MJCF robots, `"menagerie:NAME"` for
        one of MuJoCo Menagerie's (`mjcf_models`).
      **urdf_options: for a URDF or MJCF file: `arms` (required for a file, optional
        for an example or robosuite robot), `pairs`, `self_collision`, `max_vertices`,
        `geometry`, `geometry_tolerance`; for URDF also `srdf`, `package_dirs`; see
        `dlgjk_jax.robot_from_urdf` and `robot_from_mjcf`.

    Returns:
      The `Robot`, in SI units.

    Raises:
      RobotFileError: the file is missing or malformed, or URDF options are given
        for a TOML robot; the message names the file and the offending field.
      KeyError: an unknown example robot. ImportError: example-robot-data (the
        `robots` extra) is not installed.
    """
    text = str(name_or_path)
    if text.startswith("example:"):
        from .examples import example_robot

        return example_robot(text.split(":", 1)[1], **urdf_options)
    if text.startswith("robosuite:"):
        from .mjcf_models import robosuite_robot

        return robosuite_robot(text.split(":", 1)[1], **urdf_options)
    if text.startswith("menagerie:"):
        from .mjcf_models import menagerie_robot

        return menagerie_robot(text.split(":", 1)[1], **urdf_options)
    path = pathlib.Path(name_or_path)
    if path.suffix.lower() in MJCF_SUFFIXES:
        from .mjcf_reader import mjcf_robot

        return mjcf_robot(path, urdf_options)
    if path.suffix.lower() == ".urdf":
        from .urdf_reader import robot_from_urdf  # yourdfpy is an optional extra

        if urdf_options.get("arms") is None:
            raise RobotFileError(
                f"{path}: a URDF robot needs arms, e.g. arms={{'left': 'left_*', "
                f"'right': 'right_*'}} (--arms left=left_*,right=right_*)"
            )
        return robot_from_urdf(path, **urdf_options)
    given = sorted(k for k, v in urdf_options.items() if v not in (None, False, (), []))
    if given:
        raise RobotFileError(f"{name_or_path}: options {given} apply to URDF robots only")
    if not path.suffix and not path.exists():
        path = ROBOTS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        shipped = sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))
        hint = ""
        if not pathlib.Path(text).suffix:
            from .examples import EXAMPLE_ROBOTS

            if text in EXAMPLE_ROBOTS:
                hint = f"; example-robot-data's is example:{text}"
        raise RobotFileError(
            f"{name_or_path}: no such robot file (shipped robots: {shipped}{hint})"
        )
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise RobotFileError(f"{path}: not valid TOML: {err}") from err
    return robot_from_dict(data, source=str(path))
