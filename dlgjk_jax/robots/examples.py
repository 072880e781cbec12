"""The dual-arm and humanoid robots of `example-robot-data`, by name.

`example_robot("talos")` (or `load_robot("example:talos")`, `--robot example:talos` on
the command line) reads the robot's URDF from the installed `example-robot-data`
package (the `robots` extra) with arm groups that cover each arm from the shoulder to
the fingertips: hands, grippers and wrist sensors included. Its meshes resolve against
the package's own `share` folder; nothing needs to be given.
"""

from __future__ import annotations

import pathlib
from typing import NamedTuple

from .types import Robot


class ExampleRobot(NamedTuple):
    """Where an example robot's files are and how its links form arms."""

    urdf: str
    """URDF file, relative to `example-robot-data/robots/`."""
    srdf: str | None
    """SRDF file (same folder), or None when the package ships none."""
    arms: dict
    """`{arm: [link name patterns]}` (`fnmatch`), as `robot_from_urdf` takes them."""


EXAMPLE_ROBOTS = {
    "baxter": ExampleRobot(
        "baxter_description/urdf/baxter.urdf",
        "baxter_description/srdf/baxter_manipulation.srdf",
        {"left": ["left_*"], "right": ["right_*"]},
    ),
    "pr2": ExampleRobot(
        "pr2_description/urdf/pr2.urdf",
        "pr2_description/srdf/pr2.srdf",
        {"left": ["l_*"], "right": ["r_*"]},
    ),
}
"""Example robots by name. Baxter: `left_*` / `right_*` are the 11 links of each arm
with collision elements, shoulder to gripper base (121 left-against-right collider
pairs). PR2: `l_*` / `r_*` are its arms with grippers (mesh colliders; mimic finger
joints; both arms ride the shared torso lift)."""


def example_robot_share() -> pathlib.Path:
    """The `share` folder of the installed `example-robot-data` wheel: it holds
    `example-robot-data/robots/` and is the folder its `package://` URIs resolve in.

    Raises:
      ImportError: the package is not installed (`pip install 'dlgjk_jax[robots]'`).
    """
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ImportError(
            "example-robot-data is not installed: pip install 'dlgjk_jax[robots]'"
        ) from None
    share = pathlib.Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise ImportError(f"example-robot-data is installed but {share} has no robots/")
    return share


def example_urdf(name: str) -> pathlib.Path:
    """The URDF file of the example robot `name` (a key of `EXAMPLE_ROBOTS`).

    Raises:
      KeyError: an unknown name (the message lists the known ones).
      ImportError: example-robot-data is not installed.
    """
    if name not in EXAMPLE_ROBOTS:
        raise KeyError(f"no example robot {name!r}; known: {', '.join(sorted(EXAMPLE_ROBOTS))}")
    return example_robot_share() / "example-robot-data" / "robots" / EXAMPLE_ROBOTS[name].urdf


def example_robot(name: str = "baxter", *, srdf=False, arms=None, **options) -> Robot:
    """An example robot loaded from the installed `example-robot-data`.

    Args:
      name: a key of `EXAMPLE_ROBOTS`.
      srdf: True: apply the package's SRDF disabled pairs; a path: that SRDF; False:
        none.
      arms: arm groups to use instead of the robot's own (`robot_from_urdf`'s `arms`).
      **options: passed to `robot_from_urdf` (`self_collision=True`, `package_dirs`).

    Raises:
      KeyError: an unknown name. ImportError: example-robot-data is not installed.
      RobotFileError: see `robot_from_urdf`.
    """
    from .types import RobotFileError
    from .urdf_reader import robot_from_urdf

    urdf = example_urdf(name)
    entry = EXAMPLE_ROBOTS[name]
    if srdf is True:
        if entry.srdf is None:
            raise RobotFileError(f"example robot {name!r} ships no SRDF")
        srdf = example_robot_share() / "example-robot-data" / "robots" / entry.srdf
    return robot_from_urdf(urdf, arms=arms or entry.arms, srdf=srdf or None, **options)
