"""The two-level DLGJK check (paper section 4.3, Algorithms 1 and 2).

For each arm pair, DLNet judges every state first; only the states it flags as at
risk (`logit(p_free) <= logit_K`) go to the exact GJK check, and the robot
collides where any pair collides. In a vmapped program both branches of a `cond`
run, so skipping work needs the at-risk states gathered into a compact batch: the
first level runs as one jitted, vmapped function over the whole batch; the
flagged states of each pair are then gathered on the host and checked by
`exact_check` for that pair alone, whose power-of-two buckets keep the number of
compilations small and fixed (no recompilation in steady state).

Verdicts equal `exact_check`'s: with the shipped (certified) models, "no risk"
implies free for every configuration within the joint limits (see
`threshold.py`), and every other state is checked exactly. Distances are exact
for checked states; for states judged "no risk" the pair distance is reported as
+inf (not computed; it exceeds the model's margin).
"""

from __future__ import annotations

import functools
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .collision import (
    exact_check,
    free_tolerance,
    pair_tables,
    sphere_bounds,
    validate_q,
    within_limits,
)
from .dlnet import logit_free
from .gjk import gjk
from .model import PairModel, load_model, model_path, snap_to_grid
from .robot import Robot
from .workspace import pair_joints


class CascadeResult(NamedTuple):
    """`collision.CheckResult`'s fields plus how much work the first level saved."""

    collision: np.ndarray
    """(...) bool, True where any arm pair collides (or cannot be certified)."""
    distance: np.ndarray
    """(...) smallest computed distance, metres (+inf where no pair needed GJK)."""
    pair_collision: np.ndarray
    """(..., n_pairs) bool per arm pair."""
    pair_distance: np.ndarray
    """(..., n_pairs) metres; +inf where DLNet judged the pair free (not computed)."""
    converged: np.ndarray
    """(...) bool, every GJK query that ran converged."""
    gjk_states: np.ndarray
    """(n_pairs,) int, number of states sent to GJK per pair."""
    at_risk: np.ndarray
    """(..., n_pairs) bool, the first level's verdict (True: GJK was called)."""


def first_level_logit(model: PairModel, joints, q: jax.Array) -> jax.Array:
    """() logit of p_free for one (n_joints,) configuration (Algorithm 1, steps 2-4)."""
    la, sa, lb, sb = joints
    reduced = jnp.stack([q[la] - q[lb], q[sa], q[sb]])
    x = model.normaliser(snap_to_grid(model, reduced))
    return logit_free(model.params, x, model.hidden)


class DLGJK:
    """Two-level self-collision checker of a robot: DLNet gate, then exact GJK."""

    def __init__(
        self,
        robot: Robot,
        models: Sequence[PairModel],
        pairs: Sequence[Sequence[str]] | None = None,
    ):
        """Args:
        robot: the robot the models were trained for.
        models: one `PairModel` per checked pair (any order).
        pairs: arm pairs to check (default `robot.pairs`), like `exact_check`'s.
        """
        self.robot = robot
        by_pair = {m.metadata["pair"]: m for m in models}
        self.pairs = tuple(tuple(p) for p in (robot.pairs if pairs is None else pairs))
        for p in self.pairs:
            robot.pair_index(p)
        missing = ["-".join(p) for p in self.pairs if "-".join(p) not in by_pair]
        if missing:
            raise ValueError(f"no DLNet model for pair(s) {missing} of robot {robot.name!r}")
        self.models = tuple(by_pair["-".join(p)] for p in self.pairs)
        for m in self.models:
            if m.metadata["robot_fingerprint"] != robot.fingerprint:
                raise ValueError(
                    f"model for {m.metadata['pair']} was trained for another robot description"
                )
        self._first_level = jax.jit(self._first_level_impl)

    @classmethod
    def pretrained(cls, robot: Robot) -> "DLGJK":
        """The models shipped with the package (`dlgjk_jax/models/`), verified on load."""
        return cls(robot, [load_model(model_path(robot, p), robot, p) for p in robot.pairs])

    @classmethod
    def from_files(cls, robot: Robot, paths) -> "DLGJK":
        return cls(robot, [load_model(p, robot) for p in paths])

    def _first_level_impl(self, q: jax.Array) -> jax.Array:
        """(N, n_joints) -> (N, n_pairs) bool at risk (GJK needed)."""
        risks = []
        for pair, m in zip(self.pairs, self.models, strict=True):
            kernel = functools.partial(first_level_logit, m, pair_joints(self.robot, pair))
            logits = jax.vmap(kernel)(q)
            risks.append(~(logits > m.logit_k))  # NaN logits are at risk
        ok = within_limits(self.robot, q)
        return jnp.stack(risks, -1) | ~ok[:, None]

    def at_risk(self, q) -> np.ndarray:
        """(..., n_pairs) bool: the first level's verdict per pair (True: GJK needed)."""
        arr = np.asarray(q, np.float32)
        flat = arr.reshape(-1, self.robot.n_joints)
        n = len(flat)
        size = max(64, 1 << max(n - 1, 0).bit_length())  # power-of-two buckets
        padded = np.zeros((size, self.robot.n_joints), np.float32)
        padded[:n] = flat
        padded[n:] = (self.robot.lower + self.robot.upper) / 2
        risk = np.asarray(self._first_level(jnp.asarray(padded)))[:n]
        return risk.reshape(arr.shape[:-1] + (len(self.pairs),))

    def check(self, q, *, on_invalid: str = "raise", progress: bool = False) -> CascadeResult:
        """Check a batch of configurations (Algorithm 2).

        Args:
          q: (..., n_joints) joint values, SI units.
          on_invalid: `"raise"` or `"collision"` (see `collision.validate_q`).
          progress: progress bars (stderr) over each pair's GJK chunks.

        Returns:
          `CascadeResult` with leading shape `q.shape[:-1]`; its verdicts equal
          `exact_check`'s.
        """
        arr = validate_q(self.robot, q, on_invalid=on_invalid).astype(np.float32)
        batch = arr.shape[:-1]
        flat = arr.reshape(-1, self.robot.n_joints)
        n, n_pairs = len(flat), len(self.pairs)
        risk = self.at_risk(flat)
        pair_collision = np.zeros((n, n_pairs), bool)
        pair_distance = np.full((n, n_pairs), np.inf, np.float32)
        converged = np.ones(n, bool)
        for p, pair in enumerate(self.pairs):
            idx = np.flatnonzero(risk[:, p])
            if len(idx) == 0:
                continue
            res = exact_check(
                self.robot,
                flat[idx],
                pairs=[pair],
                on_invalid="collision",
                progress=progress and f"GJK {'-'.join(pair)}",
            )
            pair_collision[idx, p] = res.collision
            pair_distance[idx, p] = res.distance
            converged[idx] &= res.converged
        out = CascadeResult(
            collision=pair_collision.any(-1),
            distance=pair_distance.min(-1),
            pair_collision=pair_collision,
            pair_distance=pair_distance,
            converged=converged,
            gjk_states=risk.sum(0),
            at_risk=risk,
        )
        return out._replace(
            **{
                f: getattr(out, f).reshape(batch + getattr(out, f).shape[1:])
                for f in (
                    "collision",
                    "distance",
                    "pair_collision",
                    "pair_distance",
                    "converged",
                    "at_risk",
                )
            }
        )


class Guard:
    """Real-time gate for one command at a time (the paper's 50 Hz control mode).

    `allow(q)` validates the command in NumPy and then makes one jitted call,
    `_guard_kernel`: forward kinematics, the three DLNets, and -- only when some
    pair is at risk (a non-vmapped `lax.cond` really skips) -- one GJK batch over
    the collider pairs of the at-risk arm pairs whose bounding spheres touch.
    One dispatch and one GJK loop whatever the number of at-risk pairs: on CPU
    the per-call and per-iteration overheads, not the arithmetic, set the
    latency. Verdicts equal `DLGJK.check`'s (same first level, same certified
    sphere bound and GJK rule as `exact_check`).
    """

    def __init__(self, robot: Robot, models: Sequence[PairModel]):
        self._cascade = DLGJK(robot, models)
        self.robot = robot
        self._lower = robot.lower.astype(np.float32)
        self._upper = robot.upper.astype(np.float32)
        kernel = functools.partial(_guard_kernel, robot, self._cascade.models)
        self._kernel = jax.jit(kernel).lower(jnp.zeros(robot.n_joints, jnp.float32)).compile()
        self._kernel(jnp.asarray((self._lower + self._upper) / 2))  # warm-up

    @classmethod
    def pretrained(cls, robot: Robot) -> "Guard":
        return cls(robot, DLGJK.pretrained(robot).models)

    def allow(self, q, *, on_invalid: str = "raise") -> bool:
        """Whether one command may be sent: True only if no arm pair collides.

        Args:
          q: (n_joints,) joint values, SI units.
          on_invalid: `"raise"` (ValueError for NaN, infinite, out-of-limit or
            wrongly shaped input) or `"collision"` (such input is refused: False).
        """
        arr = np.asarray(q, np.float32)
        if arr.shape != (self.robot.n_joints,):
            raise ValueError(f"q must have shape ({self.robot.n_joints},), got {arr.shape}")
        if not (
            np.all(np.isfinite(arr)) and np.all(arr >= self._lower) and np.all(arr <= self._upper)
        ):
            if on_invalid == "collision":
                return False
            validate_q(self.robot, arr[None])  # raises, naming the joint
        return bool(self._kernel(arr))


def _guard_kernel(robot: Robot, models: Sequence[PairModel], q: jax.Array) -> jax.Array:
    """() bool, True if the (n_joints,) float32 command `q` may be sent.

    First level as `DLGJK._first_level_impl` (Algorithm 1); the exact level checks
    collider pair k only if its arm pair is at risk and its sphere lower bound is
    <= `free_tolerance` (otherwise the sphere bound certifies it free, as in
    `exact_check`); unneeded lanes get two coincident-free single points, which
    converge in one GJK iteration, so the loop runs as long as the needed lanes.
    """
    pairs = tuple(tuple(p) for p in robot.pairs)
    risk = []
    for pair, m in zip(pairs, models, strict=True):
        logit = first_level_logit(m, pair_joints(robot, pair), q)
        risk.append(~(logit > m.logit_k))  # NaN logits are at risk
    risk = jnp.stack(risk) | ~within_limits(robot, q)

    def exact(q):
        col_a, col_b, owner, _ = pair_tables(robot, pairs)
        points, sphere_lower, _ = sphere_bounds(robot, pairs, q)
        need = risk[owner] & ~(sphere_lower > free_tolerance(q.dtype))
        far = jnp.zeros_like(points[0]).at[:, 0].set(1.0)
        pa = jnp.where(need[:, None, None], points[col_a], jnp.zeros_like(far))
        pb = jnp.where(need[:, None, None], points[col_b], far)
        res = jax.vmap(gjk)(pa, pb)
        free = res.converged & (res.distance_lower_bound > free_tolerance(q.dtype))
        return jnp.any(need & ~free)

    collide = jax.lax.cond(jnp.any(risk), exact, lambda q: jnp.array(False), q)
    return ~collide & within_limits(robot, q)
