"""`load_robot`: one entry for every robot source, dispatching to its reader.

Readers import the types, never this module, so there is no import cycle (after
MJX's `io.py` beside its `types.py`).
"""

from __future__ import annotations

import pathlib
import tomllib

from .toml_reader import robot_from_dict
from .types import Robot, RobotFileError

ROBOTS_DIR = pathlib.Path(__file__).parent
"""The shipped robot description files (`four_arm.toml`)."""


def load_robot(name_or_path: str | pathlib.Path, **urdf_options) -> Robot:
    """Read and validate a robot description.

    Args:
      name_or_path: a shipped robot's name (`"four_arm"`), a path to a `.toml` file,
        or a path to a `.urdf` file.
      **urdf_options: for a URDF: `arms` (required), `pairs`, `srdf`, `package_dirs`,
        `self_collision`, `max_vertices`; see `dlgjk_jax.robot_from_urdf`.

    Returns:
      The `Robot`, in SI units.

    Raises:
      RobotFileError: the file is missing or malformed; the message names the file
        and the offending field.
    """
    path = pathlib.Path(name_or_path)
    if path.suffix.lower() == ".urdf":
        from .urdf_reader import robot_from_urdf  # yourdfpy is an optional extra

        return robot_from_urdf(path, **urdf_options)
    if urdf_options:
        raise TypeError(f"options {sorted(urdf_options)} apply to URDF files only")
    if not path.suffix and not path.exists():
        path = ROBOTS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        shipped = sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))
        raise RobotFileError(f"{name_or_path}: no such robot file (shipped robots: {shipped})")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise RobotFileError(f"{path}: not valid TOML: {err}") from err
    return robot_from_dict(data, source=str(path))
