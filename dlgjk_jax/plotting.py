"""Figures with matplotlib (imported lazily; used by `dlgjk figure`)."""

from __future__ import annotations

import numpy as np

from .kinematics import forward_kinematics
from .robot import Robot


def plot_front_view(robot: Robot, q, ax=None, *, title: str | None = None):
    """Front view (base y-z plane, looking along -x) of all colliders at one pose.

    Args:
      robot: the robot.
      q: (n_joints,) joint values, SI units.
      ax: a matplotlib Axes (default: a new figure).

    Returns:
      The Axes. Lengths are drawn in millimetres.
    """
    import matplotlib.pyplot as plt
    from scipy.spatial import ConvexHull

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5))
    frames = np.asarray(forward_kinematics(robot, np.asarray(q, np.float64)))
    hatches = {"LS": "//", "LF": "..", "RF": "\\\\", "RS": "xx"}
    for c in robot.colliders:
        t = frames[robot.arm_index(c.arm), c.frame]
        yz = (c.points @ t[:3, :3].T + t[:3, 3])[:, 1:] * 1000
        hull = yz[ConvexHull(yz).vertices]
        ax.fill(hull[:, 0], hull[:, 1], facecolor="0.85", edgecolor="0.1",
                hatch=hatches.get(c.arm, ""), linewidth=1.0)
    for a, arm in enumerate(robot.arm_names):
        origin = frames[a, 1, :3, 3] * 1000
        ax.annotate(arm, (origin[1], origin[2]), xytext=(0, 12), textcoords="offset points",
                    ha="center", fontsize=11, fontweight="bold")
        ax.plot(frames[a, 1:3, 1, 3] * 1000, frames[a, 1:3, 2, 3] * 1000, "k-", lw=2)
    ax.set_aspect("equal")
    ax.set_xlabel("base y (mm)")
    ax.set_ylabel("base z (mm)")
    ax.set_title(title or f"{robot.name}: colliders, front view")
    return ax


def save_home_figure(robot: Robot, path: str) -> None:
    """PNG of the robot at zero shoulder angles, lifts at 250 mm (README figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    q = np.zeros(robot.n_joints)
    for arm in robot.arm_names:
        q[robot.joint_index(arm, "lift")] = 0.25
    ax = plot_front_view(robot, q, title="four_arm at zero shoulder angles (Table 2 as "
                         "printed: LF up, RF down)")
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=110)
    plt.close(ax.figure)
