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
import warnings
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .collision import (
    exact_check,
    free_tolerance,
    invalid_values,
    pair_tables,
    robot_home,
    sphere_bounds,
    validate_q,
    within_limits,
    wrap_continuous,
)
from .dlnet import logit_free
from .gjk import DEFAULT_ITERATIONS, constants, init, step
from .model import PairModel, load_model, model_path, require_trusted, snap_to_grid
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
    certified: bool = True
    """Every "free" verdict holds for the configuration as given. False only for a
    checker built with `trust="grid-only"`: its models' "no risk" was verified on the
    grid states only, and an off-grid state it calls free may collide."""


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
        *,
        trust: str = "certified",
    ):
        """Args:
        robot: the robot the models were trained for.
        models: one `PairModel` per checked pair (any order).
        pairs: arm pairs to check (default `robot.pairs`), like `exact_check`'s.
        trust: `"certified"` (default) accepts certified models only, whose "free"
          holds for every configuration; `"grid-only"` also accepts paper-mode
          models (verified on grid states only), and every result then carries
          `certified=False`.

        Raises:
          ModelError: a model fails `model.require_trusted` (another robot, a
            paper-mode model without `trust="grid-only"`, a sampled model).
          ValueError: a pair without a model.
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
            require_trusted(m, robot, trust)
        self.trust = trust
        self.certified = all(m.metadata["mode"] == "certified" for m in self.models)
        if not self.certified:
            warnings.warn(
                f"DLGJK for {robot.name!r} with trust='grid-only': paper-mode models can call "
                f"off-grid colliding states free",
                stacklevel=2,
            )
        self._first_level = jax.jit(self._first_level_impl)

    @classmethod
    def pretrained(cls, robot: Robot) -> "DLGJK":
        """The models shipped with the package (`dlgjk_jax/models/`), verified on load."""
        return cls(robot, [load_model(model_path(robot, p), robot, p) for p in robot.pairs])

    @classmethod
    def from_files(cls, robot: Robot, paths, *, trust: str = "certified") -> "DLGJK":
        """A checker from `.dlnet` files (one per pair; see `__init__` for `trust`)."""
        return cls(robot, [load_model(p, robot) for p in paths], trust=trust)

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
        """(..., n_pairs) bool: the first level's verdict per pair (True: GJK needed).

        Args:
          q: (..., n_joints) joint values, SI units; invalid states are at risk.
        """
        arr = validate_q(self.robot, q, on_invalid="collision").astype(np.float32)
        risk = self._risk(arr.reshape(-1, self.robot.n_joints))
        return risk.reshape(arr.shape[:-1] + (len(self.pairs),))

    def _risk(self, flat: np.ndarray) -> np.ndarray:
        """(N, n_joints) validated float32 -> (N, n_pairs) bool, padded to power-of-two
        buckets (a fixed set of compilations)."""
        n = len(flat)
        size = max(64, 1 << max(n - 1, 0).bit_length())
        padded = np.empty((size, self.robot.n_joints), np.float32)
        padded[:n] = flat
        padded[n:] = robot_home(self.robot)
        return np.asarray(self._first_level(jnp.asarray(padded)))[:n]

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
        risk = self._risk(flat)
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
            certified=self.certified,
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

    `allow(q)` validates the command and runs the first level in NumPy: the three
    DLNets as one block-diagonal network (four small matrix products, no dispatch).
    Only when some pair is at risk does it make one jitted call, `_guard_exact`:
    forward kinematics and one GJK batch over the collider pairs of the at-risk arm
    pairs that the sphere-and-capsule bound does not certify. One dispatch and one GJK
    loop whatever the number of at-risk pairs: on CPU the per-call and per-iteration
    overheads, not the arithmetic, set the latency. Verdicts equal `DLGJK.check`'s
    (the same certified models, the same certified sphere-and-capsule bound and GJK
    rule as `exact_check`).
    """

    def __init__(self, robot: Robot, models: Sequence[PairModel], *, trust: str = "certified"):
        """Args:
        robot: the robot the models were trained for.
        models: one `PairModel` per arm pair of the robot.
        trust: as `DLGJK`'s (`"grid-only"` sets `certified` False).
        """
        self._cascade = DLGJK(robot, models, trust=trust)
        self.robot = robot
        self.certified = self._cascade.certified
        """Every True of `allow` holds for the command as given (see `DLGJK`)."""
        self._first = _BlockNetwork(robot, self._cascade.pairs, self._cascade.models)
        kernel = functools.partial(_guard_exact, robot, self._cascade.pairs)
        example = (jnp.zeros(robot.n_joints, jnp.float32), jnp.ones(len(models), bool))
        self._kernel = jax.jit(kernel).lower(*example).compile()
        self._kernel(jnp.asarray(robot_home(robot)), example[1])  # warm-up

    @classmethod
    def pretrained(cls, robot: Robot) -> "Guard":
        return cls(robot, DLGJK.pretrained(robot).models)

    def at_risk(self, q) -> np.ndarray:
        """(n_pairs,) bool, the first level's verdict for one valid (n_joints,) command."""
        return self._first(wrap_continuous(self.robot, np.asarray(q)).astype(np.float32))

    def allow(self, q, *, on_invalid: str = "raise") -> bool:
        """Whether one command may be sent: True only if no arm pair collides.

        Args:
          q: (n_joints,) joint values, SI units (continuous joints wrapped here, in
            the command's own precision, as `validate_q` does).
          on_invalid: `"raise"` (ValueError for NaN, infinite, out-of-limit or
            wrongly shaped input) or `"collision"` (such input is refused: False).
        """
        arr = np.asarray(q)
        if arr.shape != (self.robot.n_joints,):
            raise ValueError(f"q must have shape ({self.robot.n_joints},), got {arr.shape}")
        if not np.issubdtype(arr.dtype, np.floating):
            arr = arr.astype(np.float32)
        arr = wrap_continuous(self.robot, arr).astype(np.float32)
        if invalid_values(self.robot, arr).any():
            if on_invalid == "collision":
                return False
            validate_q(self.robot, arr[None])  # raises, naming the joint
        risk = self._first(arr)
        if not risk.any():
            return True  # DLNet: no risk for any pair (certified)
        return not bool(self._kernel(arr, risk))


class _BlockNetwork:
    """The first level of all pairs for one float32 state, in NumPy (Algorithm 1,
    steps 2-4): reduced coordinates, grid rounding (certified models), normalisation,
    and the pairs' DLNets as one network with block-diagonal layers."""

    def __init__(self, robot: Robot, pairs, models: Sequence[PairModel]):
        joints = np.array([pair_joints(robot, p) for p in pairs])  # (n_pairs, 4)
        self.la, self.sa, self.lb, self.sb = joints.T
        f32 = np.float32
        axes = [m.metadata["grid"]["axes"] for m in models]
        self.lower = np.array([[a["lower"] for a in ax] for ax in axes], f32)
        self.step = np.array([[a["step"] for a in ax] for ax in axes], f32)
        self.top = np.array([[a["count"] - 1 for a in ax] for ax in axes], f32)
        self.rounded = np.array([m.rounded for m in models])[:, None]
        self.center = np.array([m.normaliser.center for m in models], f32)
        self.half = np.array([m.normaliser.half_range for m in models], f32)
        self.logit_k = np.array([m.logit_k for m in models])
        per_model = []
        for m in models:
            layers = m.params["params"]
            per_model.append(
                [
                    (np.asarray(layers[f"Dense_{i}"]["kernel"]), layers[f"Dense_{i}"]["bias"])
                    for i in range(len(layers))
                ]
            )
        if len({len(layers) for layers in per_model}) != 1:
            raise ValueError("the pairs' DLNets must have the same number of layers")
        self.layers = []
        for i in range(len(per_model[0])):
            blocks = [layers[i] for layers in per_model]
            w = np.zeros((sum(k.shape[0] for k, _ in blocks), sum(k.shape[1] for k, _ in blocks)))
            r = c = 0
            for k, _ in blocks:
                w[r : r + k.shape[0], c : c + k.shape[1]] = k
                r, c = r + k.shape[0], c + k.shape[1]
            bias = np.concatenate([np.asarray(b) for _, b in blocks])
            self.layers.append((w.astype(f32), bias.astype(f32)))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """(n_joints,) float32 -> (n_pairs,) bool at risk (NaN logits are at risk)."""
        reduced = np.stack([q[self.la] - q[self.lb], q[self.sa], q[self.sb]], -1)
        snapped = (
            self.lower
            + np.clip(np.round((reduced - self.lower) / self.step), 0, self.top) * self.step
        )
        x = ((np.where(self.rounded, snapped, reduced) - self.center) / self.half).reshape(-1)
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0)
        return ~(x > self.logit_k)


def _guard_exact(robot: Robot, pairs, q: jax.Array, risk: jax.Array) -> jax.Array:
    """() bool: some at-risk pair collides at the (n_joints,) float32 command `q`.

    Collider pair k is checked only if its arm pair is at risk (`risk`, (n_pairs,)
    bool) and its sphere/capsule lower bound is <= `free_tolerance` (otherwise the
    bound certifies it free, as in `exact_check`); unneeded lanes get two separated
    single points, which converge in one GJK iteration. All lanes iterate in one
    loop (`gjk.step`, the per-lane rule of `gjk`), which stops as soon as one needed
    lane is done and not certified free: the command is refused whatever the other
    lanes give, so a colliding command costs the iterations of its fastest overlap.
    """
    col_a, col_b, owner, _ = pair_tables(robot, pairs)
    points, sphere_lower, _ = sphere_bounds(robot, pairs, q)
    need = risk[owner] & ~(sphere_lower > free_tolerance(q.dtype))
    far = jnp.zeros_like(points[0]).at[:, 0].set(1.0)
    pa = jnp.where(need[:, None, None], points[col_a], jnp.zeros_like(far))
    pb = jnp.where(need[:, None, None], points[col_b], far)
    a, b, tol = jax.vmap(lambda x, y: constants(x, y, None))(pa, pb)

    def free(st):  # `finish`'s rule on the loop state (the points are finite here)
        return st.converged & ~st.overlap & (st.lower > free_tolerance(q.dtype))

    def cond(carry):
        i, st = carry
        refused = need & st.done & ~free(st)
        return (i < DEFAULT_ITERATIONS) & jnp.any(~st.done) & ~jnp.any(refused)

    def body(carry):
        i, st = carry
        new = jax.vmap(step)(a, b, st, tol)
        return i + 1, jax.tree.map(lambda n, o: jnp.where(_lanes(st.done, n), o, n), new, st)

    _, st = jax.lax.while_loop(cond, body, (jnp.int32(0), jax.vmap(init)(a, b)))
    return jnp.any(need & ~free(st)) | ~within_limits(robot, q)


def _lanes(done: jax.Array, x: jax.Array) -> jax.Array:
    """(n,) lane mask broadcast against a (n, ...) loop-state leaf."""
    return done.reshape(done.shape + (1,) * (x.ndim - 1))
