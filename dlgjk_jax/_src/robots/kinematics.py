"""Forward kinematics of link trees: D-H arms (paper Eq. 1 and Eq. 2) and URDF robots.

Every link frame is `T_parent @ origin @ motion(axis, q) @ post` (`robot.Link`): URDF's
joint model (origin, then a rotation about or translation along the axis) with an
optional fixed transform after the motion, which carries a D-H row's fixed part. The
kernel `link_frames` handles one configuration and only the links asked for (and their
ancestors); `forward_kinematics` vmaps it over any leading batch shape of `q`. The
link data is static (numpy, from the hashable `Robot`), so identity origins and posts
and fixed joints cost nothing in the compiled program.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry.native_library import LINK_POSES_TARGETS, check_backend, dispatch
from .types import Link, Robot, joint_dtype


def compose(first: jax.Array, second: jax.Array) -> jax.Array:
    """(4, 4) product first @ second, written as broadcast-and-sum so that XLA fuses
    it across a vmapped batch (a batched 4x4 `dot` is far slower on CPU)."""
    return jnp.sum(first[:, :, None] * second[None, :, :], axis=1)


def joint_motion(axis: np.ndarray, prismatic: bool, q: jax.Array) -> jax.Array:
    """(4, 4) motion of one joint: rotation by `q` radians about the unit `axis`
    (Rodrigues' formula) or translation by `q` metres along it.

    Args:
      axis: (3,) unit axis in the joint frame (static).
      prismatic: True for a translation, False for a rotation (static).
      q: () joint value, metres or radians.
    """
    axis = np.asarray(axis, np.float64)
    dtype = q.dtype
    if prismatic:
        shift = q * jnp.asarray(axis, dtype)
        top = jnp.concatenate([jnp.eye(3, dtype=dtype), shift[:, None]], axis=1)
    else:
        x, y, z = axis
        k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        rot = (
            jnp.asarray(np.eye(3), dtype)
            + jnp.sin(q) * jnp.asarray(k, dtype)
            + (1 - jnp.cos(q)) * jnp.asarray(k @ k, dtype)
        )
        top = jnp.concatenate([rot, jnp.zeros((3, 1), dtype)], axis=1)
    return jnp.concatenate([top, jnp.array([[0, 0, 0, 1]], dtype)], axis=0)


def link_frames(
    links: Sequence[Link],
    q: jax.Array,
    wanted: Sequence[int] | None = None,
    shift: np.ndarray | None = None,
) -> dict[int, jax.Array]:
    """Frames of the `wanted` links (default all) for one configuration.

    Args:
      links: the tree, parents before children (static).
      q: (n_joints,) joint values, metres or radians.
      wanted: static link indices; their ancestors are computed too.
      shift: static (3,) point of T0, metres: the frames are taken relative to it (its
        value subtracted from every translation, in float64 before the cast), so
        float rounding scales with the distance from it, not from T0's origin.

    Returns:
      {link index: (4, 4) transform from the base frame T0 (moved by -shift)}, metres.
    """
    need = set(range(len(links))) if wanted is None else set()
    for i in wanted or ():
        while i >= 0 and i not in need:
            need.add(i)
            i = links[i].parent
    dtype = q.dtype
    frames: dict[int, jax.Array] = {}
    for i in sorted(need):  # static, short: unrolled (XLA fuses it; scan does not)
        link = links[i]
        frame = None if link.parent < 0 else frames[link.parent]
        if not np.array_equal(link.origin, np.eye(4)) or frame is None:
            origin = np.array(link.origin, np.float64)
            if frame is None and shift is not None:
                origin[:3, 3] -= shift
            origin = jnp.asarray(origin, dtype)
            frame = origin if frame is None else compose(frame, origin)
        if link.joint >= 0:
            value = link.scale * q[link.joint] + link.offset
            motion = joint_motion(link.axis, link.prismatic, value)
            if link.post is not None:
                motion = compose(motion, jnp.asarray(link.post, dtype))
            frame = compose(frame, motion)
        elif link.post is not None:
            frame = compose(frame, jnp.asarray(link.post, dtype))
        frames[i] = frame
    return frames


def link_poses(
    robot: Robot,
    q: jax.Array,
    wanted: Sequence[int],
    *,
    shift: np.ndarray | None = None,
    backend: str | None = "jax",
) -> tuple[jax.Array, jax.Array]:
    """Rotations and translations of the `wanted` links at one configuration.

    Args:
      robot: the robot (static).
      q: (n_joints,) float32 or float64 joint values, metres or radians.
      wanted: static link indices, W of them (repeats allowed).
      shift: static (3,) point of T0, metres, as `link_frames`.
      backend: "jax" (default: `link_frames`, differentiable, every platform),
        "native" (the XLA FFI custom call, CPU only, not differentiable: the same
        products in the same order, equal to rounding), or None (native on CPU where
        built, else JAX).

    Returns:
      (rot, trans): (W, 3, 3) and (W, 3), link frame to T0 (moved by -shift), metres.

    Raises:
      ValueError: a bad `backend`, or "native" where the kernel is not available.
    """
    wanted = tuple(int(i) for i in wanted)
    check_backend(backend)
    key = None if shift is None else tuple(float(x) for x in np.asarray(shift, np.float64))

    def reference(x):
        frames = link_frames(robot.links, x, wanted, shift=shift)
        stacked = jnp.stack([frames[i] for i in wanted])
        return stacked[:, :3, :3], stacked[:, :3, 3]

    def native(x):
        links, transforms, motion = (jnp.asarray(t) for t in link_tables(robot, key))
        rot = jax.ShapeDtypeStruct((len(wanted), 3, 3), x.dtype)
        trans = jax.ShapeDtypeStruct((len(wanted), 3), x.dtype)
        call = jax.ffi.ffi_call(
            LINK_POSES_TARGETS[np.dtype(x.dtype)][0], (rot, trans), vmap_method="expand_dims"
        )
        return call(x, links, transforms.astype(x.dtype), motion.astype(x.dtype),
                    jnp.asarray(wanted, jnp.int32))  # fmt: skip

    return dispatch(backend, native, reference, q)


@functools.lru_cache(maxsize=None)
def link_tables(robot: Robot, shift: tuple[float, ...] | None):
    """The native kernels' static link tables (NumPy, float64 geometry): links (L, 4)
    int32 [parent, joint, prismatic, flags], transforms (L, 2, 3, 4) [origin, post],
    motion (L, 14) [axis, scale, offset, K^2] (see link_poses.cc)."""
    n = len(robot.links)
    links = np.zeros((n, 4), np.int32)
    transforms = np.zeros((n, 2, 3, 4))
    motion = np.zeros((n, 14))
    for i, link in enumerate(robot.links):
        origin = np.array(link.origin, np.float64)
        if link.parent < 0 and shift is not None:
            origin[:3, 3] -= np.asarray(shift)
        has_origin = not np.array_equal(link.origin, np.eye(4))
        flags = int(has_origin) | (int(link.post is not None) << 1)
        links[i] = (link.parent, link.joint, int(link.prismatic), flags)
        transforms[i, 0] = origin[:3]
        transforms[i, 1] = (np.eye(4) if link.post is None else link.post)[:3]
        x, y, z = np.asarray(link.axis, np.float64)
        k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
        motion[i] = np.concatenate([[x, y, z, link.scale, link.offset], (k @ k).ravel()])
    return links, transforms, motion


def robot_frames(robot: Robot, q: jax.Array) -> jax.Array:
    """All link frames for one configuration.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values in `robot.joint_names` order, SI units.

    Returns:
      (n_links, 4, 4) transforms from T0, in `robot.links` order.
    """
    frames = link_frames(robot.links, q)
    return jnp.stack([frames[i] for i in range(len(robot.links))])


@functools.partial(jax.jit, static_argnums=0)
def _batched_frames(robot: Robot, q_flat: jax.Array) -> jax.Array:
    return jax.vmap(functools.partial(robot_frames, robot))(q_flat)


def forward_kinematics(robot: Robot, q: jax.Array) -> jax.Array:
    """Transforms from the base frame T0 to every frame of every arm.

    Args:
      robot: the robot.
      q: (..., n_joints) joint values in `robot.joint_names` order, metres for
        prismatic joints, radians for revolute ones.

    Returns:
      (..., n_links, 4, 4) homogeneous transforms, metres, in `robot.links` order.
    """
    q = jax.device_put(q) if isinstance(q, np.ndarray) else jnp.asarray(q)  # no jit(stage)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        joint_dtype(q.dtype)  # refuses complex, boolean or text values
        q = q.astype(jnp.result_type(float))
    if q.shape[-1:] != (robot.n_joints,):
        raise ValueError(f"q must have shape (..., {robot.n_joints}), got {q.shape}")
    batch = q.shape[:-1]
    frames = _batched_frames(robot, q.reshape(-1, robot.n_joints))
    return frames.reshape(batch + frames.shape[1:])


@functools.lru_cache(maxsize=None)
def robot_centre(robot: Robot) -> np.ndarray:
    """(3,) float64 point of T0 near the robot, metres: the mean of the frames in which
    its joints move that no joint moves (every arm's first joint frame).

    Collision checks pose the colliders relative to it (`link_frames(shift=...)`):
    distances do not change, and float32 rounding of the poses then scales with the
    robot's own size, not with its distance from T0's origin (a cell placed 600 m out
    would otherwise carry eps * 600 m = 7e-5 m in every vertex).
    """
    static: dict[int, np.ndarray] = {}  # links whose frame no joint moves
    anchors = []
    for i, link in enumerate(robot.links):
        parent = np.eye(4) if link.parent < 0 else static.get(link.parent)
        if parent is None:
            continue
        frame = parent @ link.origin
        if link.joint >= 0:
            anchors.append(frame[:3, 3])
            continue
        static[i] = frame if link.post is None else frame @ link.post
    if not anchors:
        anchors = [frame[:3, 3] for frame in static.values()]
    return np.mean(anchors, axis=0) if anchors else np.zeros(3)


@functools.lru_cache(maxsize=None)
def motion_bounds(robot: Robot) -> np.ndarray:
    """(n_joints,) rho_k: metres of collider-point motion per unit of joint k.

    A revolute joint k turns the points of the colliders below it about its axis, which
    passes through its joint frame's origin o. A point p of a collider on link f, with
    links m_1 (moved by k) .. m_r = f on the way down, lies within
    `|t(post_1)| + sum_{m_2..m_r} (|t(origin)| + stroke + |t(post)|) + |p|_local` of o,
    whatever the configuration (`t` the translation part; stroke the largest |q| of a
    prismatic joint, 0 for a revolute one); when f = m_1 the distance from the axis is
    computed exactly (`post_1 @ p` projected off the axis). A prismatic joint moves the
    points by exactly its change (rho = |scale|). Joints shared by several links (mimic)
    take the sum of their links' bounds.
    """
    rho = np.zeros(robot.n_joints)
    links = robot.links
    stroke = _strokes(robot)
    for k_link, link in enumerate(links):
        if link.joint < 0:
            continue
        best = 0.0
        for c in robot.colliders:
            path = []  # links from c.link up to k_link
            i = c.link
            while i >= 0 and i != k_link:
                path.append(i)
                i = links[i].parent
            if i != k_link:
                continue
            if link.prismatic:
                best = 1.0
                continue
            post = np.eye(4) if link.post is None else link.post
            if not path:
                local = c.points @ post[:3, :3].T + post[:3, 3]
                axial = local @ link.axis
                radial = np.linalg.norm(local - axial[:, None] * link.axis, axis=1)
                best = max(best, float(radial.max()))
                continue
            reach = _shift(link.post) + float(np.linalg.norm(c.points, axis=1).max())
            for m in path:
                reach += _shift(links[m].origin) + stroke[m] + _shift(links[m].post)
            best = max(best, reach)
        rho[link.joint] += abs(link.scale) * best
    return rho


def reach_bound(robot: Robot) -> float:
    """Metres: no collider point is farther than this from T0's origin, at any
    configuration (sum of the link offsets and prismatic strokes down to each collider)."""
    stroke = _strokes(robot)
    best = 0.0
    for c in robot.colliders:
        reach, i = float(np.linalg.norm(c.points, axis=1).max()), c.link
        while i >= 0:
            link = robot.links[i]
            reach += _shift(link.origin) + stroke[i] + _shift(link.post)
            i = link.parent
        best = max(best, reach)
    return best


def _strokes(robot: Robot) -> np.ndarray:
    """(n_links,) largest |translation| a link's prismatic joint can add, metres."""
    stroke = np.zeros(len(robot.links))
    for i, link in enumerate(robot.links):
        if link.joint >= 0 and link.prismatic:
            lo, hi = robot.lower[link.joint], robot.upper[link.joint]
            stroke[i] = abs(link.scale) * max(abs(lo), abs(hi)) + abs(link.offset)
    return stroke


def _shift(transform: np.ndarray | None) -> float:
    """|translation| of a (4, 4) transform, metres (0 for None)."""
    return 0.0 if transform is None else float(np.linalg.norm(transform[:3, 3]))
