"""Where the installed `example-robot-data` keeps its robots: the one place that
finds its `share` folder (the example robots' files, and the folder `package://` URIs
of its robots resolve in)."""

from __future__ import annotations

import pathlib

ROBOTS = "example-robot-data/robots"
"""The robots' folder, relative to the share folder."""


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
    if not (share / ROBOTS).is_dir():
        raise ImportError(f"example-robot-data is installed but {share} has no robots/")
    return share


def example_robots_folder() -> pathlib.Path:
    """`example_robot_share() / ROBOTS`: the folder of the robots' description packages
    (`baxter_description`, `panda_description`, ...). ImportError as there."""
    return example_robot_share() / ROBOTS
