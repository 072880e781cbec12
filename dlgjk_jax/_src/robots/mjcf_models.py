"""MJCF robots by name: robosuite's robot models (`load_robot("robosuite:baxter")`).

robosuite ships its robots as MJCF files, meshes beside them
(`robosuite/models/assets/robots/NAME/robot.xml`). They are read where robosuite is
installed, without importing it (its import pulls in its simulation stack), and
compiled by MuJoCo (`mjcf_reader.robot_from_mjcf`). The two-armed ones have default
arms; any other takes `arms=`.
"""

from __future__ import annotations

import importlib.util
import pathlib

from .mjcf_reader import mjcf_robot
from .types import Robot

ROBOSUITE_ARMS = {
    "baxter": {"left": "left_*", "right": "right_*"},
    "tiago": {"left": ["arm_left_*", "left_hand"], "right": ["arm_right_*", "right_hand"]},
}
"""Default arms (body-name patterns) of robosuite's two-armed robots."""


def robosuite_folder() -> pathlib.Path:
    """robosuite's robot models folder.

    Raises:
      ImportError: robosuite is not installed (the message says how to get it).
    """
    spec = importlib.util.find_spec("robosuite")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("robosuite's robots need robosuite: pip install robosuite")
    return pathlib.Path(next(iter(spec.submodule_search_locations))) / "models/assets/robots"


def robosuite_mjcf(name: str) -> pathlib.Path:
    """The MJCF file of robosuite's robot `name` ("baxter", "panda", ...).

    Raises:
      KeyError: no such robot (the message lists robosuite's). ImportError: as
        `robosuite_folder`.
    """
    folder = robosuite_folder()
    path = folder / name / "robot.xml"
    if not path.is_file():
        known = sorted(p.parent.name for p in folder.glob("*/robot.xml"))
        raise KeyError(f"robosuite:{name}: no such robosuite robot; robots: {', '.join(known)}")
    return path


def robosuite_robot(name: str, **options) -> Robot:
    """robosuite's robot `name` as a `Robot` (`robot_from_mjcf`; `arms` defaults to
    `ROBOSUITE_ARMS[name]`, other options as `robot_from_mjcf` takes them).

    Raises:
      KeyError, ImportError: as `robosuite_mjcf`. RobotFileError: as `robot_from_mjcf`,
        or no arms given for a robot without default ones.
    """
    path = robosuite_mjcf(name)
    if options.get("arms") is None and name in ROBOSUITE_ARMS:
        options = {**options, "arms": ROBOSUITE_ARMS[name]}
    return mjcf_robot(path, options)
