"""Figures with matplotlib (the `plots` extra, imported lazily by `pyplot`; used by
`dlgjk figure`, the `--plot` options and the notebooks)."""

from __future__ import annotations

import pathlib

import numpy as np

from ..files import atomic_path
from ..robots.kinematics import forward_kinematics
from ..robots.types import Robot

PLOTS_EXTRA = "plots need matplotlib, the 'plots' extra: pip install 'dlgjk_jax[plots]'"


def pyplot(*, to_file: bool):
    """`matplotlib.pyplot`; `to_file` selects the Agg backend (figures written to files,
    no display). Raises ImportError (one line naming the extra) without matplotlib."""
    try:
        import matplotlib
    except ImportError as err:
        raise ImportError(PLOTS_EXTRA) from err
    if to_file:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> None:
    """Write `fig` to `path` atomically (`files.atomic_path`), in the format its suffix
    names (PNG, SVG, PDF), at 110 dpi."""

    path = pathlib.Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png")


def plot_front_view(robot: Robot, q, ax=None, *, title: str | None = None):
    """Front view (base y-z plane, looking along -x) of all colliders at one pose.

    Args:
      robot: the robot.
      q: (n_joints,) joint values, SI units.
      ax: a matplotlib Axes (default: a new figure).

    Returns:
      The Axes. Lengths are drawn in millimetres.
    """
    from scipy.spatial import ConvexHull

    plt = pyplot(to_file=False)

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5))
    frames = np.asarray(forward_kinematics(robot, np.asarray(q, np.float64)))  # (n_links, 4, 4)
    hatches = ("//", "..", "\\\\", "xx", "--", "++", "oo")
    for c in robot.colliders:
        t = frames[c.link]
        yz = (c.points @ t[:3, :3].T + t[:3, 3])[:, 1:] * 1000
        hull = yz[ConvexHull(yz).vertices]
        ax.fill(
            hull[:, 0],
            hull[:, 1],
            facecolor="0.85",
            edgecolor="0.1",
            hatch=hatches[robot.arm_index(c.arm) % len(hatches)],
            linewidth=1.0,
        )
    for arm in robot.arm_names:  # the arm's name above its colliders
        t_points = [
            c.points @ frames[c.link][:3, :3].T + frames[c.link][:3, 3]
            for c in robot.colliders
            if c.arm == arm
        ]
        if not t_points:
            continue
        yz = np.concatenate(t_points)[:, 1:] * 1000
        ax.annotate(
            arm,
            (yz[:, 0].mean(), yz[:, 1].max()),
            xytext=(0, 6),
            textcoords="offset points",
            ha="center",
            fontsize=11,
            fontweight="bold",
        )
    ax.set_aspect("equal")
    ax.set_xlabel("base y (mm)")
    ax.set_ylabel("base z (mm)")
    ax.set_title(title or f"{robot.name}: colliders, front view")
    return ax


def save_home_figure(robot: Robot, path: str) -> None:
    """PNG of the robot at zero joint values (clipped to the limits), lifts at 250 mm
    (`docs/four_arm_home.png` for four_arm).

    Args:
      path: the PNG file to write (its folder must exist).
    """
    plt = pyplot(to_file=True)

    q = np.clip(np.zeros(robot.n_joints), *robot.sample_range)
    lifts = [f"{arm}.lift" for arm in robot.arm_names if f"{arm}.lift" in robot.joint_names]
    for name in lifts:
        q[robot.joint_names.index(name)] = 0.25
    title = f"{robot.name} at zero joint values" + (", lifts at 250 mm" if lifts else "")
    if robot.name == "four_arm":
        title = "four_arm at zero shoulder angles (Table 2 as printed: LF up, RF down)"
    ax = plot_front_view(robot, q, title=title)
    ax.figure.tight_layout()
    save_figure(ax.figure, path)
    plt.close(ax.figure)


def plot_collision_maps(dataset, hvalues=None, *, path=None):
    """Collision maps of a DL-Train dataset: verdict and distance over
    (shoulder_a, shoulder_b) at a few Hvalues (the paper's Figs. 9-11, as maps).

    Args:
      dataset: a `dataset.Dataset` of kind `"dl-train"`.
      hvalues: (k,) Hvalues in metres (default: five spread over the range); the
        nearest grid values are drawn.
      path: if given, the figure is saved there as PNG.

    Returns:
      The matplotlib Figure: top row colliding (black) / free (white), bottom row
      distance in millimetres (cividis, readable in grey).
    """
    plt = pyplot(to_file=path is not None)

    if dataset.grid.kind != "dl-train":
        raise ValueError("collision maps are drawn from DL-Train datasets (axes Hvalue, shoulders)")
    h_axis, sa_axis, sb_axis = dataset.grid.axes
    h_all = h_axis.values(np.arange(h_axis.count))
    if hvalues is None:
        hvalues = h_all[np.linspace(0, h_axis.count - 1, 5).round().astype(int)]
    rows = [int(np.argmin(np.abs(h_all - h))) for h in np.atleast_1d(hvalues)]
    extent = [
        np.degrees(sb_axis.lower),
        np.degrees(sb_axis.values(sb_axis.count - 1)),
        np.degrees(sa_axis.lower),
        np.degrees(sa_axis.values(sa_axis.count - 1)),
    ]
    fig, axes = plt.subplots(
        2, len(rows), figsize=(3.0 * len(rows) + 1.2, 6.6), squeeze=False, layout="constrained"
    )
    vmax = float(dataset.distance.max()) * 1000
    for col, h in enumerate(rows):
        top, bottom = axes[0, col], axes[1, col]
        top.imshow(
            dataset.collision[h], origin="lower", extent=extent, cmap="gray_r", vmin=0, vmax=1
        )
        top.set_title(
            f"Hvalue = {h_all[h] * 1000:.0f} mm\n{dataset.collision[h].mean():.1%} colliding"
        )
        im = bottom.imshow(
            dataset.distance[h].astype(np.float32) * 1000,
            origin="lower",
            extent=extent,
            cmap="cividis",
            vmin=0,
            vmax=vmax,
        )
        for ax in (top, bottom):
            ax.set_xlabel(f"{sb_axis.name} (deg)")
            if col == 0:
                ax.set_ylabel(f"{sa_axis.name} (deg)")
    fig.colorbar(im, ax=list(axes[1]), label="minimum distance (mm)", shrink=0.9)
    meta = dataset.metadata
    fig.suptitle(
        f"{meta['robot']} {meta['pair']}: exact GJK over the DL-Train grid "
        f"\n(top: colliding in black; bottom: minimum distance)"
    )
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_fig18(fig18: dict, robot: Robot, out_dir) -> pathlib.Path:
    """The paper's Fig. 18 over time: cumulative GJK calls along the demo path,
    global GJK against DLGJK, for LF-RF and for the four-arm robot.

    Args:
      fig18: `bench.paper.bench_paper(...)["fig18"]` (needs its per-state `at_risk` (T, n_pairs)).
      robot: the robot (pair names).
      out_dir: folder; the figure is written there as `fig18_gjk_calls.png`.

    Returns:
      The PNG path.
    """
    plt = pyplot(to_file=True)

    risk = np.asarray(fig18["at_risk"], bool)
    steps = np.arange(1, len(risk) + 1)
    front = robot.pair_index(("LF", "RF")) if ("LF", "RF") in robot.pairs else 0
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for ax, (label, cols) in zip(
        axes, (("LF-RF", [front]), ("four-arm", list(range(len(robot.pairs))))), strict=True
    ):
        ax.plot(steps, steps * len(cols), color="0.6", ls="--", label="global GJK")
        ax.plot(steps, np.cumsum(risk[:, cols].sum(1)), color="k", label="DLGJK")
        ax.set_xlabel("path state")
        ax.set_ylabel("GJK calls (cumulative)")
        ax.set_title(f"{label}: {int(risk[:, cols].sum())} of {len(risk) * len(cols)} calls")
        ax.legend(loc="upper left")
    fig.suptitle(f"{robot.name}: GJK calls along the {len(risk)}-state demo path (Fig. 18)")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "fig18_gjk_calls.png"
    save_figure(fig, path)
    plt.close(fig)
    return path
