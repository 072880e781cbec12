"""`dlgjk view`: a robot's colliders along a path, in 3D in the browser (viser).

`scene_state` is the pure computation of what the page shows, for a whole path at once:
the posed collider vertices (float32 forward kinematics, as `exact_check` poses them),
every collider pair of every checked arm pair (`collider_pair_distances` vmapped, one
jitted call over all states), each arm pair's nearest collider pair with its witness
points, and `exact_check`'s verdict of each state. `serve` draws it with viser (an
optional extra, imported only there): one mesh per collider (its convex hull), one
colour per arm and red for the colliders of a colliding pair, for each arm pair a
segment between the witness points labelled with its distance in mm, and a panel with a
slider over the states, the verdict and the per-pair distances. Moving the slider only
switches between the precomputed states.

The one rule: the verdict shown is `exact_check`'s for that state, so "free" is never
shown where `exact_check` says collision; a collider is red only in an arm pair that
`exact_check` finds colliding.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import threading

import jax
import jax.numpy as jnp
import numpy as np

from ..batching import padded_chunks
from ..checking.colliders import pair_tables, posed_colliders, used_colliders
from ..checking.exact import exact_check
from ..checking.limits import robot_home, validate_q
from ..checking.pair_distances import pair_kernel
from ..compilation_cache import persistent_kernel
from ..geometry.gjk_distance import DEFAULT_ITERATIONS
from ..robots.kinematics import robot_centre
from ..robots.types import Robot

SCENE_CHUNK = 4096
"""States per compiled `scene_state` call (padded to `batching.padded_size`)."""
MAX_VIEW_STATES = 4096
"""A longer path goes onto the slider at this many evenly spaced states (memory of the
posed vertices and the page), plus its first colliding one; the command says so."""
ARM_COLOURS = ((66, 135, 245), (46, 170, 90), (240, 160, 40), (150, 90, 200), (0, 170, 180))
"""RGB colours of the arms, in `robot.arm_names` order (cycled); red marks collision."""
COLLISION_COLOUR = (230, 30, 30)
LINE_COLOURS = ((20, 20, 20), (200, 0, 200), (0, 120, 120), (130, 80, 0))
"""RGB colours of the arm pairs' nearest-pair segments, in `robot.pairs` order."""
CAMERA_DISTANCE = 1.0
"""Initial camera distance from the colliders' centre, in units of their extent."""
CAMERA_DIRECTION = np.array([1.0, -0.45, 0.4])
"""Initial camera direction from the colliders' centre (world frame, +z up)."""
AMBIENT_LIGHT = 0.8
"""Intensity of the ambient light added to viser's default lights."""
VIEW_EXTRA = "pip install -e '.[view]'"
MAX_PORT = 65535
"""The largest TCP port (`--port`: 0 to this; 0 lets the system pick a free one)."""


@dataclasses.dataclass(frozen=True)
class SceneState:
    """What the page shows for T states of one robot (NumPy arrays, host side)."""

    q: np.ndarray
    """(T, n_joints) float32 joint values as checked (continuous joints wrapped), SI."""
    vertices: np.ndarray
    """(T, n_colliders, n_max, 3) float32 world-frame collider vertices, metres, padded
    by repeating the first vertex (`collider_tables`)."""
    nearest: np.ndarray
    """(T, n_pairs, 2) int collider indices (into `robot.colliders`) of each arm pair's
    nearest collider pair (a colliding one where there is one)."""
    point_a: np.ndarray
    """(T, n_pairs, 3) GJK witness point on the nearest pair's first collider, metres."""
    point_b: np.ndarray
    """(T, n_pairs, 3) GJK witness point on its second collider, metres."""
    nearest_distance: np.ndarray
    """(T, n_pairs) GJK distance of the nearest pair, metres (0 when overlapping)."""
    collider_pair_collision: np.ndarray
    """(T, K) bool, GJK's verdict per collider pair (`pair_tables` order) by
    `exact_check`'s rule: not certified free (converged and lower bound above
    `free_tolerance`), or the state out of limits."""
    collider_collision: np.ndarray
    """(T, n_colliders) bool, drawn red: in a colliding collider pair of an arm pair
    that `exact_check` finds colliding (its nearest pair, if GJK flagged none)."""
    collision: np.ndarray
    """(T,) bool, `exact_check`'s verdict: the one shown."""
    pair_collision: np.ndarray
    """(T, n_pairs) bool, `exact_check`'s verdict per arm pair."""
    pair_distance: np.ndarray
    """(T, n_pairs) `exact_check`'s smallest distance per arm pair, metres."""

    @property
    def n_states(self) -> int:
        return len(self.q)


@functools.partial(jax.jit, static_argnames=("robot",))
def _scene_kernel(q, *, robot):
    """Posed vertices and every checked collider pair (`collider_pair_distances`) of
    (T, n_joints) states.

    Returns:
      (vertices (T, n_col, n_max, 3), nearest (T, n_pairs) index into the K collider
      pairs, point_a and point_b (T, n_pairs, 3), distance (T, n_pairs), collide (T, K)).
    """
    _, _, _, groups = pair_tables(robot, robot.pairs)
    vertices = jax.vmap(lambda x: posed_colliders(robot, x)[0])(q)
    kernel = functools.partial(pair_kernel, robot, pairs=robot.pairs, iterations=DEFAULT_ITERATIONS)
    res = jax.vmap(kernel)(q)
    t = q.shape[0]
    # nearest: a colliding pair first (key 0), else the smallest distance; padding +inf
    key = jnp.where(res.collision, 0.0, res.distance)
    key = jnp.concatenate([key, jnp.full((t, 1), jnp.inf, key.dtype)], 1)
    best = jnp.argmin(key[:, groups], -1)  # (T, n_pairs) position in each group
    nearest = jnp.asarray(groups)[jnp.arange(len(groups))[None], best]
    rows = jnp.arange(t)[:, None]
    back = jnp.asarray(robot_centre(robot), q.dtype)  # posed relative to it: back to T0
    return (
        vertices + back[None, None, None],
        nearest,
        res.point_a[rows, nearest],
        res.point_b[rows, nearest],
        res.distance[rows, nearest],
        res.collision,
    )


def scene_state(robot: Robot, q) -> SceneState:
    """What the page shows for each of T states, in one batched call.

    Args:
      robot: the robot.
      q: (T, n_joints) or (n_joints,) joint values, SI units; validated (continuous
        joints wrapped in float64), then computed in float32, as `exact_check` does.

    Returns:
      `SceneState` with T states (1 for a single configuration).

    Raises:
      ValueError: a bad shape, or a NaN, infinite or out-of-limit value (`validate_q`:
        the message names joint and state).
    """
    q = validate_q(robot, np.atleast_2d(np.asarray(q))).astype(np.float32)  # wrap, then cast
    if q.ndim != 2:
        raise ValueError(f"q must have shape (T, {robot.n_joints}), got {q.shape}")
    parts = []
    for start, stop, size in padded_chunks(len(q), SCENE_CHUNK):  # few compiled shapes
        part = q[start:stop]
        pad = np.repeat(robot_home(robot, q.dtype)[None], size - len(part), 0)
        padded = jnp.asarray(np.concatenate([part, pad]))
        out = persistent_kernel(_scene_kernel, "scene_state", padded, robot=robot)
        parts.append([np.asarray(x)[: len(part)] for x in out])
    vertices, nearest, point_a, point_b, distance, collide = (
        np.concatenate(xs) for xs in zip(*parts, strict=True)
    )
    exact = exact_check(robot, q)
    col_a, col_b, owner, _ = pair_tables(robot, robot.pairs)
    used = np.asarray(used_colliders(robot, robot.pairs))
    ga, gb = used[col_a], used[col_b]
    # red: GJK-flagged pairs of arm pairs that exact_check finds colliding, and each such
    # arm pair's nearest pair (so an arm pair in collision always shows a red pair)
    shown = collide & exact.pair_collision[:, owner]
    rows = np.arange(len(q))[:, None]
    shown[rows, nearest] |= exact.pair_collision
    red = np.zeros((len(q), len(robot.colliders)), bool)
    for k in range(len(col_a)):
        red[:, ga[k]] |= shown[:, k]
        red[:, gb[k]] |= shown[:, k]
    return SceneState(
        q=q,
        vertices=vertices,
        nearest=np.stack([ga[nearest], gb[nearest]], -1),
        point_a=point_a,
        point_b=point_b,
        nearest_distance=distance,
        collider_pair_collision=collide,
        collider_collision=red,
        collision=np.asarray(exact.collision),
        pair_collision=np.asarray(exact.pair_collision),
        pair_distance=np.asarray(exact.pair_distance),
    )


def pair_label(pair) -> str:
    return "-".join(pair)


def verdict_text(robot: Robot, scene: SceneState, i: int, index=None, times=None) -> str:
    """The verdict line of shown state i, e.g. `state 12/799: COLLISION (LF-RF 0.0 mm)`
    or `state 3/799: free (min 41.2 mm, LF-RF)`.

    Args:
      index: (T,) the states' indices in the path (default 0..T-1).
      times: (T,) seconds from the path's start, or None.
    """
    index = np.arange(scene.n_states) if index is None else index
    last = int(index[-1])
    at = f" t={times[i]:.3f} s" if times is not None else ""
    head = f"state {int(index[i])}/{last}{at}"
    mm = scene.pair_distance[i] * 1000
    if scene.collision[i]:
        hits = np.flatnonzero(scene.pair_collision[i])
        what = ", ".join(f"{pair_label(robot.pairs[p])} {mm[p]:.1f} mm" for p in hits)
        return f"{head}: COLLISION ({what})"
    p = int(np.argmin(mm))
    return f"{head}: free (min {mm[p]:.1f} mm, {pair_label(robot.pairs[p])})"


def pair_lines(robot: Robot, scene: SceneState, i: int) -> list[str]:
    """One line per arm pair of state i: `LF-RF: 41.2 mm` (`exact_check`'s distance),
    `COLLISION` appended where it collides."""
    return [
        f"{pair_label(p)}: {scene.pair_distance[i, k] * 1000:.1f} mm"
        + (" COLLISION" if scene.pair_collision[i, k] else "")
        for k, p in enumerate(robot.pairs)
    ]


def hull_faces(points: np.ndarray) -> np.ndarray:
    """(F, 3) outward-oriented triangles of the convex hull of (n, 3) points (indices
    into `points`; duplicate padding vertices are left unused)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(np.asarray(points, np.float64))
    faces = hull.simplices.copy()
    p = hull.points
    normal = np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]])
    flip = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    return faces.astype(np.uint32)


def shown_indices(collision: np.ndarray, limit: int = MAX_VIEW_STATES) -> np.ndarray:
    """(S,) sorted path indices put on the slider: all of them up to `limit`, else
    `limit` evenly spaced ones (the first and last among them) and the first colliding
    state."""
    n = len(collision)
    if n <= limit:
        return np.arange(n)
    index = np.unique(np.linspace(0, n - 1, limit).round().astype(int))
    return np.union1d(index, np.flatnonzero(collision)[:1])


class Viewer:
    """A viser server showing a `SceneState`; `show(i)` switches to shown state i."""

    def __init__(self, robot, scene, *, host, port, index=None, times=None, title=""):
        import viser

        self.robot, self.scene, self.times = robot, scene, times
        self.index = np.arange(scene.n_states) if index is None else np.asarray(index)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(control_width="large")
        self._add_scene(title)
        self.show(0)

    def _add_scene(self, title) -> None:
        robot, scene, server = self.robot, self.scene, self.server
        allv = scene.vertices.reshape(-1, 3)
        low, high = allv.min(0), allv.max(0)
        centre = (low + high) / 2
        size = float(np.max(high - low))
        # no environment map: its first frame takes ~10 s in a software-rendered browser
        server.scene.configure_environment_map(None)
        server.scene.add_light_ambient("/ambient", intensity=AMBIENT_LIGHT)
        view = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
        server.initial_camera.look_at = centre
        server.initial_camera.position = centre + CAMERA_DISTANCE * size * view
        server.scene.add_grid(
            "/floor",
            width=1.5 * size,
            height=1.5 * size,
            cell_size=0.1,
            section_size=0.5,
            position=(centre[0], centre[1], low[2]),
        )
        self.meshes = []
        for c, col in enumerate(robot.colliders):
            n = len(col.points)
            mesh = server.scene.add_mesh_simple(
                f"/colliders/{col.arm}/{c}_{col.name}",
                scene.vertices[0, c, :n],
                hull_faces(scene.vertices[0, c, :n]),
                color=self._colour(c),
                flat_shading=True,
                opacity=0.85,
            )
            self.meshes.append((mesh, n))
        self.lines, self.labels = [], []
        for k, pair in enumerate(robot.pairs):
            name = pair_label(pair)
            colour = LINE_COLOURS[k % len(LINE_COLOURS)]
            self.lines.append(
                server.scene.add_line_segments(
                    f"/nearest/{name}", np.zeros((1, 2, 3)), colour, thickness=0.006
                )
            )
            self.labels.append(server.scene.add_label(f"/nearest/{name}_label", name))
        if title:
            server.gui.add_markdown(f"**{title}**")
        self.verdict = server.gui.add_markdown("")
        if scene.n_states > 1:
            self.slider = server.gui.add_slider(
                "state", min=0, max=scene.n_states - 1, step=1, initial_value=0
            )
            self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        self.distances = server.gui.add_markdown("")

    def _colour(self, c):
        arm = self.robot.arm_index(self.robot.colliders[c].arm)
        return ARM_COLOURS[arm % len(ARM_COLOURS)]

    def show(self, i: int) -> None:
        """Switch the scene and panel to shown state i."""
        robot, scene = self.robot, self.scene
        with self.server.atomic():
            for c, (mesh, n) in enumerate(self.meshes):
                mesh.vertices = scene.vertices[i, c, :n]
                mesh.color = COLLISION_COLOUR if scene.collider_collision[i, c] else self._colour(c)
            for k, pair in enumerate(robot.pairs):
                a, b = scene.point_a[i, k], scene.point_b[i, k]
                self.lines[k].points = np.stack([a, b])[None]
                self.labels[k].position = (a + b) / 2
                mm = scene.nearest_distance[i, k] * 1000
                self.labels[k].text = f"{pair_label(pair)} {mm:.1f} mm"
            self.verdict.content = verdict_text(robot, scene, i, self.index, self.times)
            self.distances.content = "  \n".join(pair_lines(robot, scene, i))

    @property
    def url(self) -> str:
        host = self.server.get_host()
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.server.get_port()}/"

    def stop(self, timeout: float = 5.0) -> None:
        """Stops the server, waiting at most `timeout` seconds: viser's shutdown joins its
        event loop, which a slow or half-closed browser connection can hold, and Ctrl-C
        must end `dlgjk view` promptly (its threads are daemons and die with it)."""

        def quiet_stop():
            with contextlib.redirect_stdout(io.StringIO()):
                self.server.stop()

        worker = threading.Thread(target=quiet_stop, daemon=True)
        worker.start()
        worker.join(timeout)


def import_viser():
    """Import viser, or raise a one-line ImportError naming the extra."""
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ImportError(f"dlgjk view needs viser: {VIEW_EXTRA}") from None


def check_address(host: str, port: int) -> None:
    """Refuse, in one line, an address viser would wait on for ever: a host that does not
    resolve or is not this machine's, a port that cannot be bound for another reason
    than being taken (viser takes the next free one then, up to the last port).

    Raises:
      ValueError: naming `--host` / `--port`.
    """
    import errno
    import socket

    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
    except (OSError, UnicodeError) as err:
        raise ValueError(f"--host {host}: not an address to listen on ({err})") from None
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as err:
            if err.errno == errno.EADDRINUSE and 0 < port < MAX_PORT:
                return  # taken: viser serves on the next free port
            raise ValueError(
                f"--host {host} --port {port}: cannot listen there ({err.strerror})"
            ) from None


HOME_SAMPLES = 4096
"""Uniform states `view_home` samples (fixed seed) when the mid-range home collides."""


def view_home(robot: Robot) -> tuple[np.ndarray, str]:
    """The state `dlgjk view` opens on without a path: the mid-range home
    (`limits.robot_home`) when `exact_check` finds it free, else the free state nearest
    to it (joint changes over each joint's range, largest first) among `HOME_SAMPLES`
    uniform states; the title says which (and which pairs the home hits).

    Returns:
      ((n_joints,) float32 state, SI units; a title for the page and the summary).
    """
    home = robot_home(robot)
    res = exact_check(robot, home[None])
    if not res.collision[0]:
        return home, f"{robot.name} home (mid-range joints, free)"
    hits = ", ".join(
        "-".join(p) for p, c in zip(robot.pairs, res.pair_collision[0], strict=True) if c
    )
    lower, upper = robot.sample_range
    rng = np.random.default_rng(0)
    q = rng.uniform(lower, upper, (HOME_SAMPLES, robot.n_joints)).astype(np.float32)
    free = q[~exact_check(robot, q).collision]
    if not len(free):
        return (
            home,
            f"{robot.name} home (mid-range joints; collides: {hits}; no free state sampled)",
        )
    span = np.maximum(upper - lower, 1e-12)
    nearest = free[np.argmin(np.abs((free - home) / span).max(1))]
    return nearest, f"{robot.name}: free state nearest the home (mid-range joints collide: {hits})"
