"""Collider pairs that collide in almost every state (MoveIt's "Always" pairs).

Meshes that overlap at a joint, or a bumper inside a base, make a pair collide wherever
the robot is: every state of such a robot is called "collision". The checker never drops
such a pair on its own (that would be a silent "free"); `dlgjk robot` lists them, with
the fraction of sampled states in which each collides, and the SRDF lines that disable
them, for the user to decide.

`colliding_fractions` checks `states` uniform states of the robot's checked range
(`Robot.sample_range`) by the exact checker's rule, every collider pair of the checked
arm pairs on its own, in the order of `pair_distances.collider_pair_table`: one direct
native call per state (`state_check.StateCheck.pair_verdicts`) where the native kernel
is built, else the fused kernel (`grouped_check`, each collider pair a group of its
own), compiled.

`warn_always_colliding` is the load-time form (`load_robot` runs it on URDF robots):
with the native kernel, `LOAD_STATES` states, and one warning naming the pairs that
collide in all of them.
"""

from __future__ import annotations

import functools
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry import grouped
from ..geometry.gjk_distance import DEFAULT_ITERATIONS
from ..robots.types import Robot
from . import state_check
from .colliders import collider_poses, grouped_tables
from .pair_distances import collider_pair_table, free_tolerance

ALWAYS_FRACTION = 0.95
"""A pair colliding in at least this fraction of the sampled states is listed."""
SURVEY_STATES = 1000
"""States sampled by default."""
SURVEY_CHUNK = 256
"""States per compiled call."""


class CollidingPair(NamedTuple):
    """A collider pair and the fraction of sampled states in which it collides."""

    link_a: str
    link_b: str
    collider_a: str
    collider_b: str
    fraction: float
    """In [0, 1]."""


def colliding_fractions(robot: Robot, *, states: int = SURVEY_STATES, seed: int = 0) -> np.ndarray:
    """(K,) fraction of `states` uniform states (seeded) in which each checked collider
    pair collides (not certified free: the checker's rule), `collider_pair_table` order.

    Raises:
      ValueError: `states` < 1.
    """
    if states < 1:
        raise ValueError(f"states must be at least 1, got {states}")
    lower, upper = robot.sample_range
    q = np.random.default_rng(seed).uniform(lower, upper, (states, robot.n_joints))
    q = q.astype(np.float32)
    if state_check.available():  # one direct native call per state: nothing to compile
        check = state_check.StateCheck(robot, robot.pairs)
        return np.mean([check.pair_verdicts(np.ascontiguousarray(x)) for x in q], axis=0)
    pad = -len(q) % SURVEY_CHUNK
    q = np.concatenate([q, np.repeat(q[:1], pad, 0)])
    hits = 0
    for start in range(0, len(q), SURVEY_CHUNK):
        collide = np.asarray(_chunk_collisions(robot, jnp.asarray(q[start : start + SURVEY_CHUNK])))
        valid = min(SURVEY_CHUNK, states - start)
        hits = hits + collide[: max(valid, 0)].sum(0)
    return np.asarray(hits, float) / states


@functools.partial(jax.jit, static_argnames=("robot", "backend"))
def _chunk_collisions(robot: Robot, q: jax.Array, backend: str | None = None) -> jax.Array:
    """(S, K) bool: every checked collider pair's verdict at S states, one compiled call:
    `grouped.grouped_check` with each collider pair a group of its own (distance mode,
    so no pair stops another), on `backend` (None: the native kernels where built)."""
    col_a, col_b, _ = collider_pair_table(robot)
    everything = tuple(range(len(robot.colliders)))
    static = grouped_tables(robot, dtype=q.dtype)
    owner = np.arange(len(col_a), dtype=np.int32)

    def one(x):
        rot, trans = collider_poses(robot, x, everything, backend=backend)
        res = grouped.grouped_check(
            *static, rot, trans, jnp.asarray(col_a, jnp.int32), jnp.asarray(col_b, jnp.int32),
            jnp.asarray(owner), n_groups=len(owner), iterations=DEFAULT_ITERATIONS,
            free_tolerance=free_tolerance(q.dtype), backend=backend,
        )  # fmt: skip
        return res.collide

    return jax.vmap(one)(q)


def nearly_always_colliding(
    robot: Robot,
    *,
    states: int = SURVEY_STATES,
    seed: int = 0,
    fraction: float = ALWAYS_FRACTION,
) -> list[CollidingPair]:
    """The collider pairs colliding in at least `fraction` of `states` sampled states,
    most often first."""
    fractions = colliding_fractions(robot, states=states, seed=seed)
    col_a, col_b, _ = collider_pair_table(robot)
    out = []
    for k in np.flatnonzero(fractions >= fraction):
        a, b = robot.colliders[col_a[k]], robot.colliders[col_b[k]]
        out.append(
            CollidingPair(
                robot.links[a.link].name,
                robot.links[b.link].name,
                a.name,
                b.name,
                float(fractions[k]),
            )  # fmt: skip
        )
    return sorted(out, key=lambda p: -p.fraction)


LOAD_STATES = 64
"""States `warn_always_colliding` samples at load time."""


class AlwaysCollidingWarning(UserWarning):
    """Collider pairs of a loaded robot collide in every sampled state: every state of
    the robot will be "collision" until they are disabled (an SRDF) or the geometry
    mended."""


def warn_always_colliding(robot: Robot, *, states: int = LOAD_STATES) -> list[CollidingPair]:
    """Warns once (Python's default filter: once per message) when some collider pairs
    collide in all `states` sampled states, naming them and `dlgjk robot`, which lists
    them with the SRDF lines that disable them. Runs only where the native kernel is
    built (no compilation at load); returns the pairs found ([] without it)."""
    if not state_check.available():
        return []
    pairs = nearly_always_colliding(robot, states=states, fraction=1.0)
    if pairs:
        shown = ", ".join(f"{p.link_a}-{p.link_b}" for p in pairs[:4])
        more = f" and {len(pairs) - 4} more" if len(pairs) > 4 else ""
        warnings.warn(
            f"robot {robot.name!r}: {len(pairs)} collider pair(s) collide in all {states} "
            f"sampled states ({shown}{more}): every state is 'collision'; `dlgjk robot` "
            f"lists them with the SRDF lines that disable them",
            AlwaysCollidingWarning,
            stacklevel=3,
        )
    return pairs


def srdf_lines(pairs: list[CollidingPair]) -> list[str]:
    """The SRDF `<disable_collisions>` lines of the pairs' links (one per link pair)."""
    links = dict.fromkeys((p.link_a, p.link_b) for p in pairs)
    return [f'<disable_collisions link1="{a}" link2="{b}" reason="Always"/>' for a, b in links]
