"""Gradient-based repair of a colliding path through the differentiable signed distance.

Beyond the paper: given a planned path (T, n_joints) whose inner states collide,
move those states by gradient descent on a clearance penalty until every state is
free with a stated clearance by `exact_check`, keeping the endpoints fixed and the
joint values inside their limits -- or say that it could not.

Objective, for the joint values Q of the inner states (float32, SI units):

    L(Q) = sum_{t, k} relu(c* - sd_tk(Q))^2                      (clearance)
         + lambda * sum_t |q_{t+1} - q_t|^2                       (smoothness)
         + mu * sum_t |q_t - q_t^0|^2                             (stay near the plan)

with sd_tk the signed distance of collider pair k at state t (`signed_distances`:
GJK's distance outside, minus EPA's penetration depth inside, so its gradient pushes
overlapping colliders apart from deep penetration, not only from grazing contact),
over the `path_cost.NEAREST_PAIRS` pairs of each state nearest by GJK's distance (the
hinge is zero beyond c*, so this is the sum over every pair wherever no more are
within c*), and c* = `target_factor` * `clearance`.
optax's Adam takes the steps; after each step the joint values are projected onto the
limits and the endpoints reset. The result is accepted only when `exact_check` finds
every state free with the clearance (its certified lower bound, never its distance
estimate) and `check_path` certifies every segment between them: a state clearance of
0 m does not make a colliding path "ok".
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..robots.types import Robot
from .exact import exact_check
from .limits import validate_q
from .motions import certified_clearance
from .optimize import projected_adam
from .pair_distances import nearest_signed_distances
from .path_cost import NEAREST_PAIRS, PATH_EPA_ITERATIONS
from .paths import check_path


class RepairResult(NamedTuple):
    path: np.ndarray
    """(T, n_joints) repaired joint values, SI units (the input where `ok` is False and
    nothing helped: always the last iterate)."""
    ok: bool
    """Every state is free with at least `clearance` by `exact_check`, and every
    segment between consecutive states is certified free (`check_path`)."""
    distance: np.ndarray
    """(T,) certified clearance of each repaired state (`exact_check`'s certified lower
    bound less its float32 allowance, `motions.certified_clearance`; 0 where
    colliding), metres."""
    initial_distance: np.ndarray
    """(T,) the same for the input path."""
    steps: int
    """Gradient steps taken."""


@functools.partial(jax.jit, static_argnames=("robot", "pairs", "smoothness", "fidelity"))
def _descend(q0, q, target, steps, learning_rate, *, robot, pairs, smoothness, fidelity):
    """`steps` projected Adam steps (`optimize.projected_adam`) on the inner states of
    the (T, n_joints) path `q`."""

    def loss(x):
        sd, _ = nearest_signed_distances(
            robot, x, NEAREST_PAIRS, pairs=pairs, epa_iterations=PATH_EPA_ITERATIONS
        )  # (T, K) of the nearest pairs; depths a guide, as the path cost's
        smooth = jnp.sum((x[1:] - x[:-1]) ** 2)
        clearance = jnp.sum(jax.nn.relu(target - sd) ** 2)
        return clearance + smoothness * smooth + fidelity * jnp.sum((x - q0) ** 2)

    return projected_adam(loss, q, robot, steps=steps, learning_rate=learning_rate)


def repair_path(
    robot: Robot,
    path,
    *,
    clearance: float = 0.005,
    pairs=None,
    target_factor: float = 2.0,
    steps: int = 200,
    rounds: int = 5,
    learning_rate: float = 5e-3,
    smoothness: float = 1.0,
    fidelity: float = 0.01,
) -> RepairResult:
    """Move the inner states of a path until each is free with `clearance`.

    Args:
      robot: the robot.
      path: (T, n_joints) joint values, SI units, T >= 3; the first and last states
        must already be free with `clearance` (they stay fixed).
      clearance: minimum certified distance (m) every state must have by
        `exact_check`, a finite number >= 0.
      pairs: arm pairs to repair and check (default `robot.pairs`).
      target_factor: the penalty aims at `target_factor * clearance`; a finite
        number > 0.
      steps: Adam steps per round (one jitted `lax.scan`), an integer >= 1.
      rounds: rounds of `steps`, each followed by an `exact_check` of the result, an
        integer >= 1.
      learning_rate: Adam step size (m or rad per step, roughly), a finite number > 0.
      smoothness: weight lambda of the squared joint differences between states, a
        finite number >= 0.
      fidelity: weight mu of the squared distance to the input path, a finite number
        >= 0.

    Returns:
      `RepairResult`; `ok` is False when `rounds` were not enough (the caller must
      not use the path then).

    Raises:
      ValueError: bad path shape or values, an option out of its range above (naming
        it), or colliding endpoints.
    """
    _check_options(
        clearance=clearance,
        target_factor=target_factor,
        steps=steps,
        rounds=rounds,
        learning_rate=learning_rate,
        smoothness=smoothness,
        fidelity=fidelity,
    )
    q0 = validate_q(robot, path).astype(np.float32)
    if q0.ndim != 2 or len(q0) < 3:
        raise ValueError(f"path must have shape (T >= 3, {robot.n_joints}), got {q0.shape}")
    pairs = robot.select_pairs(pairs)

    def distances(q):  # (T,) certified clearances; -inf where colliding, clipped to 0
        res = exact_check(robot, q, pairs=pairs)
        lower = certified_clearance(res.pair_lower_bound, res.pair_collision).min(-1)
        return np.maximum(lower, 0.0), res.collision

    def accepted(q, d, collision):  # every state free with clearance, every segment too
        if collision.any() or not np.all(d >= clearance):
            return False
        return bool(np.all(check_path(robot, q, segments=True).segment_certified))

    initial, collision = distances(q0)
    for end in (0, len(q0) - 1):
        if collision[end] or initial[end] < clearance:
            raise ValueError(
                f"path state {end} (an endpoint, kept fixed) has clearance "
                f"{initial[end] * 1000:.2f} mm < {clearance * 1000:.2f} mm"
                + (" (it collides)" if collision[end] else "")
            )
    q, d, taken = q0, initial, 0
    ok = accepted(q, d, collision)
    for _ in range(rounds):
        if ok:
            break
        q = _descend(
            jnp.asarray(q0),
            jnp.asarray(q),
            jnp.float32(target_factor * clearance),
            jnp.int32(steps),
            jnp.float32(learning_rate),
            robot=robot,
            pairs=pairs,
            smoothness=smoothness,
            fidelity=fidelity,
        )
        q = np.asarray(q)
        taken += steps
        d, collision = distances(q)
        ok = accepted(q, d, collision)
    return RepairResult(q, ok, d, initial, taken)


def _check_options(**options) -> None:
    """Refuse a `repair_path` option out of its range, naming it (before any work: a
    learning rate of inf would otherwise surface as a NaN joint value after a round)."""
    rules = {  # option: (lowest, lowest allowed, integer, what)
        "clearance": (0.0, True, False, "a finite number >= 0 (metres)"),
        "target_factor": (0.0, False, False, "a finite number > 0"),
        "steps": (1, True, True, "an integer >= 1"),
        "rounds": (1, True, True, "an integer >= 1"),
        "learning_rate": (0.0, False, False, "a finite number > 0"),
        "smoothness": (0.0, True, False, "a finite number >= 0"),
        "fidelity": (0.0, True, False, "a finite number >= 0"),
    }
    for name, value in options.items():
        lowest, closed, integer, what = rules[name]
        if integer:
            ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
            number = float(value) if ok else float("nan")
        else:
            number = _number(value)
        if not (np.isfinite(number) and (number >= lowest if closed else number > lowest)):
            raise ValueError(f"{name} must be {what}, got {value!r}")


def _number(value) -> float:
    """float(value), NaN for anything that is not a real number (bools included)."""
    if isinstance(value, (bool, np.bool_)):
        return float("nan")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return float("nan")
