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

from .robot_data import example_robots_folder
from .types import Robot, RobotFileError
from .urdf_reader import robot_from_urdf


class ExampleRobot(NamedTuple):
    """Where an example robot's files are and how its links form arms."""

    urdf: str
    """URDF file, relative to `example-robot-data/robots/`."""
    srdf: str | None
    """SRDF file (same folder), or None when the package ships none."""
    arms: dict
    """`{arm: [link name patterns]}` (`fnmatch`), as `robot_from_urdf` takes them."""
    cell: bool = False
    """True: `urdf` and `srdf` are this package's (`robots/cells/`, written by
    `tools/dual_cell.py`): a cell of arms whose meshes stay in example-robot-data."""


def _arms(left: list[str], right: list[str]) -> dict:
    return {"left": left, "right": right}


EXAMPLE_ROBOTS = {
    "baxter": ExampleRobot(
        "baxter_description/urdf/baxter.urdf",
        "baxter_description/srdf/baxter_manipulation.srdf",
        _arms(["left_*", "l_gripper_*"], ["right_*", "r_gripper_*"]),
    ),
    "pr2": ExampleRobot(
        "pr2_description/urdf/pr2.urdf",
        "pr2_description/srdf/pr2.srdf",
        _arms(["l_*"], ["r_*"]),
    ),
    "tiago_dual": ExampleRobot(
        "tiago_description/robots/tiago_dual.urdf",
        None,
        _arms(
            ["arm_left_*", "wrist_left_*", "hand_left_*"],
            ["arm_right_*", "wrist_right_*", "hand_right_*"],
        ),
    ),
    "talos": ExampleRobot(
        "talos_data/robots/talos_reduced.urdf",
        "talos_data/srdf/talos.srdf",
        _arms(
            ["arm_left_*", "wrist_left_*", "gripper_left_*"],
            ["arm_right_*", "wrist_right_*", "gripper_right_*"],
        ),
    ),
    "talos_full": ExampleRobot(
        "talos_data/robots/talos_full_v2.urdf",
        "talos_data/srdf/talos.srdf",
        _arms(
            ["arm_left_*", "wrist_left_*", "gripper_left_*"],
            ["arm_right_*", "wrist_right_*", "gripper_right_*"],
        ),
    ),
    "romeo": ExampleRobot(
        "romeo_description/urdf/romeo.urdf",
        "romeo_description/srdf/romeo.srdf",
        _arms(
            ["LShoulder*", "LElbow*", "LWrist*", "l_wrist", "LFinger*", "LThumb*"],
            ["RShoulder*", "RElbow*", "RWrist*", "r_wrist", "RFinger*", "RThumb*"],
        ),
    ),
    "icub": ExampleRobot(
        "icub_description/robots/icub.urdf",
        "icub_description/srdf/icub.srdf",
        _arms(
            ["l_shoulder_*", "l_upper_arm", "l_elbow_*", "l_forearm", "l_wrist_*", "l_hand"],
            ["r_shoulder_*", "r_upper_arm", "r_elbow_*", "r_forearm", "r_wrist_*", "r_hand"],
        ),
    ),
    "g1": ExampleRobot(
        "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf",
        None,
        _arms(
            ["left_shoulder_*", "left_elbow_*", "left_wrist_*", "left_hand_*"],
            ["right_shoulder_*", "right_elbow_*", "right_wrist_*", "right_hand_*"],
        ),
    ),
    "centauro": ExampleRobot(
        "centauro_description/urdf/centauro.urdf",
        "centauro_description/srdf/centauro.srdf",
        _arms(["arm1_*", "ball1"], ["arm2_*", "ball2"]),
    ),
    "tiago_pro": ExampleRobot(
        "tiago_pro_description/robots/tiago_pro.urdf",
        None,
        _arms(["arm_left_*", "gripper_left_*"], ["arm_right_*", "gripper_right_*"]),
    ),
    "dual_panda": ExampleRobot(
        "dual_panda.urdf",
        "dual_panda.srdf",
        _arms(
            ["left_panda_link[1-8]", "left_panda_hand", "left_panda_*finger"],
            ["right_panda_link[1-8]", "right_panda_hand", "right_panda_*finger"],
        ),
        cell=True,
    ),
    "alex": ExampleRobot(
        "alex_description/urdf/alex_sake_hands.urdf",
        "alex_description/srdf/alex_sake_hands.srdf",
        _arms(["Left*"], ["Right*"]),
    ),
}
"""Example robots by name; each arm runs from the shoulder to the fingertips (every
collision link below the arm's first joint; `dlgjk robot --robot example:NAME` lists
them). Colliders per arm and left-against-right collider pairs (without an SRDF):
baxter 17, 289 (cylinders, finger boxes; prismatic mimic fingers); pr2 13, 169 (meshes;
a torso lift both arms ride; mimic fingers); tiago_dual 47, 2,209 (hands of 36 joints;
a shared torso lift; 87 joints in q); talos 17, 289 (meshes; the grippers' joints are
fixed in this reduced model); talos_full the same with mimic gripper joints and
`package:///` mesh URIs; romeo 17, 289 (DAE meshes; mimic fingers); icub 5, 25; g1 15,
225 (hands); centauro 7, 49 (mm meshes scaled 0.001); tiago_pro 14, 196 (mimic
grippers); alex 12, 144 (OBJ meshes, two-finger grippers); dual_panda 16, 256 (two
Franka Pandas 0.6 m apart, their bases fixed to a world link; mimic fingers)."""


def example_urdf(name: str) -> pathlib.Path:
    """The URDF file of the example robot `name` (a key of `EXAMPLE_ROBOTS`).

    Raises:
      KeyError: an unknown name (the message lists the known ones).
      ImportError: example-robot-data is not installed.
    """
    if name not in EXAMPLE_ROBOTS:
        raise KeyError(f"no example robot {name!r}; known: {', '.join(sorted(EXAMPLE_ROBOTS))}")
    return _folder(EXAMPLE_ROBOTS[name]) / EXAMPLE_ROBOTS[name].urdf


def example_srdf(name: str) -> pathlib.Path | None:
    """The SRDF file the example robot `name` ships, or None.

    Raises:
      KeyError: an unknown name. ImportError: example-robot-data is not installed.
    """
    example_urdf(name)  # an unknown name: the same KeyError
    entry = EXAMPLE_ROBOTS[name]
    return None if entry.srdf is None else _folder(entry) / entry.srdf


def _folder(entry: ExampleRobot) -> pathlib.Path:
    """Where `entry`'s files are: this package's cells, or example-robot-data's robots
    (its share folder is needed either way: the meshes are there)."""
    robots = example_robots_folder()
    return CELLS if entry.cell else robots


CELLS = pathlib.Path(__file__).parent / "cells"
"""The cells of arms this package ships (`tools/dual_cell.py`)."""


def example_robot(name: str = "baxter", *, srdf=None, arms=None, **options) -> Robot:
    """An example robot loaded from the installed `example-robot-data`.

    Args:
      name: a key of `EXAMPLE_ROBOTS`.
      srdf: None (default): the package's SRDF where it ships one (its disabled pairs
        are the robot maker's: links that overlap at a joint by design, such as
        Baxter's elbow covers, would otherwise make every state "collision"), else
        none; True: the package's SRDF (an error where it ships none); a path: that
        SRDF; False: none.
      arms: arm groups to use instead of the robot's own (`robot_from_urdf`'s `arms`).
      **options: passed to `robot_from_urdf` (`self_collision=True`, `package_dirs`;
        `name` defaults to the key).

    Raises:
      KeyError: an unknown name. ImportError: example-robot-data is not installed.
      RobotFileError: see `robot_from_urdf`.
    """
    urdf = example_urdf(name)
    entry = EXAMPLE_ROBOTS[name]
    if srdf is None:
        srdf = entry.srdf is not None
    if srdf is True:
        srdf = example_srdf(name)
        if srdf is None:
            raise RobotFileError(f"example robot {name!r} ships no SRDF")
    options.setdefault("name", name)  # the key, not the URDF's <robot name>
    return robot_from_urdf(urdf, arms=arms or entry.arms, srdf=srdf or None, **options)
