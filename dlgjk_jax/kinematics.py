"""Forward kinematics of D-H arms (paper Eq. 1 and Eq. 2) and of URDF-style chains.

The kernel `arm_frames` handles one arm and one configuration; `forward_kinematics`
vmaps it over the arms of a robot and over any leading batch shape of `q`.
`chain_frames` is the same for a chain in URDF's joint model (a fixed origin, then a
rotation about or translation along an axis); robots are not yet built from it.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .robot import Robot


def dh_transform(theta: jax.Array, d: jax.Array, a: jax.Array, alpha: jax.Array) -> jax.Array:
    """The D-H link transform of the paper's Eq. (1), from frame i-1 to frame i.

    Args:
      theta: () joint angle about z_{i-1}, radians.
      d: () offset along z_{i-1}, metres.
      a: () link length along x_i, metres.
      alpha: () link twist about x_i, radians.

    Returns:
      (4, 4) homogeneous transform.
    """
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    zero, one = jnp.zeros_like(ct), jnp.ones_like(ct)
    return jnp.stack(
        [
            jnp.stack([ct, -st * ca, st * sa, a * ct]),
            jnp.stack([st, ct * ca, -ct * sa, a * st]),
            jnp.stack([zero, sa, ca, d]),
            jnp.stack([zero, zero, zero, one]),
        ]
    )


def arm_frames(
    dh: jax.Array, is_prismatic: jax.Array, base: jax.Array, q_arm: jax.Array
) -> jax.Array:
    """Chain the link transforms of one arm, the paper's Eq. (2).

    Args:
      dh: (n, 4) D-H rows [theta offset rad, d offset m, a m, alpha rad].
      is_prismatic: (n,) True where joint i moves d_i, False where it turns theta_i.
      base: (4, 4) transform from the robot base T0 to the arm's frame 0.
      q_arm: (n,) joint values, metres or radians.

    Returns:
      (n + 1, 4, 4) transforms from T0 to frames 0..n (frame 0 is `base`).
    """
    theta = dh[:, 0] + jnp.where(is_prismatic, 0.0, q_arm)
    d = dh[:, 1] + jnp.where(is_prismatic, q_arm, 0.0)
    frames = [base]
    for i in range(dh.shape[0]):  # static, short: unrolled (XLA fuses it; scan does not)
        frames.append(compose(frames[-1], dh_transform(theta[i], d[i], dh[i, 2], dh[i, 3])))
    return jnp.stack(frames)


def compose(first: jax.Array, second: jax.Array) -> jax.Array:
    """(4, 4) product first @ second, written as broadcast-and-sum so that XLA fuses
    it across a vmapped batch (a batched 4x4 `dot` is far slower on CPU)."""
    return jnp.sum(first[:, :, None] * second[None, :, :], axis=1)


def joint_motion(axis: jax.Array, is_prismatic: jax.Array, q: jax.Array) -> jax.Array:
    """(4, 4) motion of one URDF-style joint: rotation by `q` radians about the unit
    `axis` (Rodrigues' formula) or translation by `q` metres along it.

    Args:
      axis: (3,) unit axis in the joint frame.
      is_prismatic: () True for a translation, False for a rotation.
      q: () joint value, metres or radians (0 for a fixed joint).
    """
    x, y, z = axis[0], axis[1], axis[2]
    zero = jnp.zeros_like(x)
    k = jnp.stack([jnp.stack([zero, -z, y]), jnp.stack([z, zero, -x]), jnp.stack([-y, x, zero])])
    angle = jnp.where(is_prismatic, 0.0, q)
    rot = jnp.eye(3, dtype=axis.dtype) + jnp.sin(angle) * k + (1 - jnp.cos(angle)) * (k @ k)
    shift = jnp.where(is_prismatic, q, 0.0) * axis
    top = jnp.concatenate([rot, shift[:, None]], axis=1)
    return jnp.concatenate([top, jnp.array([[0, 0, 0, 1]], axis.dtype)], axis=0)


def chain_frames(
    origins: jax.Array, axes: jax.Array, is_prismatic: jax.Array, q: jax.Array
) -> jax.Array:
    """Link frames of one serial chain in URDF's joint model, for one configuration:
    frame i+1 = frame i @ origins[i] @ joint_motion(axes[i], is_prismatic[i], q[i]).

    Args:
      origins: (n, 4, 4) parent link to joint frame at q = 0, metres.
      axes: (n, 3) unit joint axes in the joint frames (a fixed joint: any axis, q = 0).
      is_prismatic: (n,) True where joint i translates.
      q: (n,) joint values, metres or radians.

    Returns:
      (n + 1, 4, 4) transforms from the chain's root link frame (index 0: identity).
    """
    frames = [jnp.eye(4, dtype=origins.dtype)]
    for i in range(origins.shape[0]):  # static, short: unrolled
        step = compose(origins[i], joint_motion(axes[i], is_prismatic[i], q[i]))
        frames.append(compose(frames[-1], step))
    return jnp.stack(frames)


def robot_frames(robot: Robot, q: jax.Array) -> jax.Array:
    """All arms' frames for one configuration.

    Args:
      robot: the robot (static).
      q: (n_joints,) joint values in `robot.joint_names` order, SI units.

    Returns:
      (n_arms, n_arm_joints + 1, 4, 4) transforms from T0.
    """
    dtype = q.dtype
    q_arms = q.reshape(robot.n_arms, robot.n_arm_joints)
    return jax.vmap(arm_frames)(
        jnp.asarray(robot.dh, dtype),
        jnp.asarray(robot.is_prismatic),
        jnp.asarray(robot.base, dtype),
        q_arms,
    )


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
      (..., n_arms, n_arm_joints + 1, 4, 4) homogeneous transforms, metres.
    """
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.result_type(float))
    if q.shape[-1:] != (robot.n_joints,):
        raise ValueError(f"q must have shape (..., {robot.n_joints}), got {q.shape}")
    batch = q.shape[:-1]
    frames = _batched_frames(robot, q.reshape(-1, robot.n_joints))
    return frames.reshape(batch + frames.shape[1:])


@functools.lru_cache(maxsize=None)
def motion_bounds(robot: Robot) -> np.ndarray:
    """(n_joints,) rho_k: metres of collider-point motion per unit of joint k.

    For joint k of an arm (D-H joint k turns about z of frame k), a point of a
    collider on frame f > k lies within `sum_{m=k}^{f-1} (|a_m| + |d_m| + stroke_m)
    + |p|_local` of frame k's origin, whatever the configuration; for f = k + 1 the
    distance from the axis is exact (z-rotation and z-translation leave it unchanged).
    Prismatic joints move points by exactly the joint's change (rho = 1).
    """
    rho = np.zeros(robot.n_joints)
    n = robot.n_arm_joints
    for arm, name in enumerate(robot.arm_names):
        dh = robot.dh[arm]
        sl = slice(arm * n, (arm + 1) * n)
        stroke = np.where(
            robot.is_prismatic[arm], np.maximum(abs(robot.lower[sl]), abs(robot.upper[sl])), 0
        )
        for k in range(n):
            j = arm * n + k
            if robot.is_prismatic[arm, k]:
                rho[j] = 1.0 if any(c.arm == name and c.frame > k for c in robot.colliders) else 0.0
                continue
            for c in robot.colliders:
                if c.arm != name or c.frame <= k:
                    continue
                if c.frame == k + 1:
                    a, alpha = dh[k, 2], dh[k, 3]
                    ca, sa = np.cos(alpha), np.sin(alpha)
                    # Tx(a) Rx(alpha) p, radial part about z
                    x = c.points[:, 0] + a
                    y = ca * c.points[:, 1] - sa * c.points[:, 2]
                    r = float(np.sqrt(x**2 + y**2).max())
                else:
                    links = sum(
                        abs(dh[m, 1]) + abs(dh[m, 2]) + stroke[m] for m in range(k, c.frame)
                    )
                    r = float(links + np.linalg.norm(c.points, axis=1).max())
                rho[j] = max(rho[j], r)
    return rho
