"""Batched trajectory optimisation: many candidate paths improved at once, and a path
counted as found only when it is certified.

`optimize_paths(robot, paths)` descends `path_cost` (signed-distance hinge, joint
limits, smoothness) on all B candidate paths together with optax's Adam, in the spirit
of cuRobo's parallel seeds (Sundaralingam et al., ICRA 2023): `seeds` more candidates
per given path start from it with Gaussian noise on its inner waypoints. The endpoints
stay fixed and the joints inside their limits. After each round of `steps`, every
candidate goes to `check_paths(segments=True)`, which certifies each state and each
motion between consecutive states; the cost is only the guide, and a path is returned
as found only when that check calls it free.
"""

from __future__ import annotations

import functools
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..robots.types import Robot
from .limits import validate_q
from .path_cost import path_cost
from .paths import DEFAULT_RESOLUTION, check_paths


class OptimizeResult(NamedTuple):
    """What `optimize_paths` found."""

    path: np.ndarray
    """(T, n_joints) the certified candidate of least cost, or where none is certified
    the candidate of least cost (then `found` is False: do not execute it)."""
    found: bool
    """`path` is certified free by `check_paths(segments=True)`."""
    cost: float
    """`path`'s `path_cost` total."""
    paths: np.ndarray
    """(C, T, n_joints) every candidate after the last round, C = B * (1 + seeds)."""
    free: np.ndarray
    """(C,) bool: each candidate certified free."""
    steps: int
    """Adam steps taken per candidate."""
    seconds: float
    """Wall time of the call, compilation included."""


def projected_adam(loss, x, robot: Robot, *, steps, learning_rate):
    """x after `steps` Adam steps on `loss`, for paths x of shape (..., T, n_joints): the
    inner waypoints move, projected onto the joint limits after each step; the first and
    last stay. Traceable, `steps` and `learning_rate` too (one `lax.fori_loop`, so one
    compiled descent serves every step count and rate); the one descent rule of
    `optimize_paths` and `repair_path`."""
    lower, upper = (
        jnp.broadcast_to(jnp.asarray(v, x.dtype), x.shape) for v in (robot.lower, robot.upper)
    )
    t = jnp.arange(x.shape[-2])
    inner = jnp.broadcast_to(((t > 0) & (t < x.shape[-2] - 1))[:, None], x.shape)
    opt = optax.adam(learning_rate)

    def step(_, carry):
        p, state = carry
        grad = jax.grad(loss)(p)
        updates, state = opt.update(jnp.where(inner, grad, 0.0), state, p)
        moved = jnp.clip(optax.apply_updates(p, updates), lower, upper)
        return jnp.where(inner, moved, p), state

    return jax.lax.fori_loop(0, steps, step, (x, opt.init(x)))[0]


@functools.partial(jax.jit, static_argnames=("robot", "margin"))
def _descend(x, steps, learning_rate, *, robot, margin):
    """(paths after `projected_adam` on the summed `path_cost` of (C, T, n_joints) paths,
    (C,) each one's `path_cost` total after it): the costs in the same compiled kernel,
    so the caller compiles no other."""

    def loss(p):
        return jnp.sum(path_cost(robot, p, margin).total)

    x = projected_adam(loss, x, robot, steps=steps, learning_rate=learning_rate)
    return x, path_cost(robot, x, margin).total


def optimize_paths(
    robot: Robot,
    paths,
    *,
    margin: float = 0.02,
    seeds: int = 0,
    noise: float = 0.1,
    steps: int = 50,
    rounds: int = 8,
    learning_rate: float = 0.03,
    resolution: float = DEFAULT_RESOLUTION,
    seed: int = 0,
) -> OptimizeResult:
    """Improve B candidate paths at once until one is certified free.

    Args:
      robot: the robot.
      paths: (B, T, n_joints) or (T, n_joints) candidate paths, SI units, T >= 3; each
        path's first and last states are its start and goal (kept fixed, and they must be
        free). The cost sees the waypoints only, so give enough of them that the motion
        between two is short (`resample_path`; some 0.05 rad per step works on
        `four_arm`).
      margin: metres of clearance the cost aims at (`path_cost`), >= 0.
      seeds: extra candidates per path, from it with noise on its inner waypoints, >= 0.
      noise: standard deviation of that noise, radians or metres, >= 0.
      steps: Adam steps per round, >= 1. rounds: rounds, >= 1; after each, every
        candidate is checked, and the call returns once one is certified.
      learning_rate: Adam's step size (radians or metres per step, roughly), > 0.
      resolution: `check_paths`' segment resolution.
      seed: the noise's random seed.

    Returns:
      `OptimizeResult`; `found` only where `check_paths(segments=True)` certifies the path.

    Raises:
      ValueError: a bad shape, option or joint value, or a start or goal that collides
        (naming the path and the state).
    """
    _check(margin=margin, seeds=seeds, noise=noise, steps=steps, rounds=rounds,
           learning_rate=learning_rate)  # fmt: skip
    t0 = time.perf_counter()
    q = validate_q(robot, paths).astype(np.float32)
    q = q[None] if q.ndim == 2 else q
    if q.ndim != 3 or q.shape[1] < 3:
        raise ValueError(f"paths must have shape (B, T >= 3, {robot.n_joints}), got {q.shape}")
    _check_endpoints(robot, q)
    x = _seeded(robot, q, seeds, noise, seed)
    free = np.zeros(len(x), bool)
    taken = 0
    for _ in range(rounds):
        x, cost = _descend(jnp.asarray(x), jnp.int32(steps), jnp.float32(learning_rate),
                           robot=robot, margin=float(margin))  # fmt: skip
        x, cost, taken = np.asarray(x), np.asarray(cost), taken + steps
        free = check_paths(robot, x, segments=True, resolution=resolution).free
        if free.any():
            break
    best = int(np.argmin(np.where(free, cost, np.inf)) if free.any() else np.argmin(cost))
    seconds = time.perf_counter() - t0
    return OptimizeResult(x[best], bool(free[best]), float(cost[best]), x, free, taken, seconds)


def _seeded(robot: Robot, q: np.ndarray, seeds: int, noise: float, seed: int) -> np.ndarray:
    """(B * (1 + seeds), T, n) the paths, then per path `seeds` copies with Gaussian noise
    on the inner waypoints, clipped to the joint limits."""
    rng = np.random.default_rng(seed)
    copies = np.repeat(q, seeds, axis=0)
    jitter = rng.normal(0.0, noise, copies.shape).astype(np.float32)
    jitter[:, [0, -1]] = 0.0
    lower, upper = robot.sample_range
    copies = np.clip(copies + jitter, lower, upper).astype(np.float32)
    return np.concatenate([q, copies])


def _check_endpoints(robot: Robot, q: np.ndarray) -> None:
    """ValueError naming the first path whose start or goal is not certified free."""
    ends = check_paths(robot, q[:, [0, -1]], segments=False).collision
    for b, t in zip(*np.nonzero(ends), strict=True):
        which, state = ("start", 0) if t == 0 else ("goal", q.shape[1] - 1)
        raise ValueError(f"path {b}: its {which} (state {state}) collides")


def _check(**options) -> None:
    """ValueError naming the first option out of its range."""
    rules = {
        "margin": lambda v: v >= 0,
        "seeds": lambda v: isinstance(v, int) and v >= 0,
        "noise": lambda v: v >= 0,
        "steps": lambda v: isinstance(v, int) and v >= 1,
        "rounds": lambda v: isinstance(v, int) and v >= 1,
        "learning_rate": lambda v: v > 0,
    }
    for name, value in options.items():
        if isinstance(value, bool) or not (np.isfinite(value) and rules[name](value)):
            raise ValueError(f"optimize_paths: {name} out of range: {value!r}")
