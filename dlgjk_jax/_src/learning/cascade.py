"""The two-level DLGJK check (paper section 4.3, Algorithms 1 and 2).

For each arm pair, DLNet judges every state first; only the states it flags as at
risk (`logit(p_free) <= logit_K`) go to the exact GJK check, and the robot
collides where any pair collides. In a vmapped program both branches of a `cond`
run, so skipping work needs the at-risk states gathered into a compact batch: the
first level runs as one jitted, vmapped function over the whole batch; the
flagged states of each pair are then gathered on the host and checked by
`exact_check` for that pair alone, whose padded sizes (`batching.py`) keep the number of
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

from ..batching import padded_chunks
from ..checking.exact import exact_check_validated
from ..checking.limits import robot_home, validate_q, within_limits
from ..robots.types import Robot, is_scene_pair
from .dlnet import logit_free
from .model_file import PairModel, load_model, model_path, require_trusted, snap_to_grid
from .reduction import pair_joints

FIRST_LEVEL_CHUNK = 1 << 20
"""States per compiled call of the first level (`batching.padded_size` below it)."""


class CascadeResult(NamedTuple):
    """`checking.exact.CheckResult`'s fields plus how much work the first level saved."""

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
    gjk_calls: np.ndarray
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
    return logit_free(model.params, x, model.hidden, backend=None)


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
        self.pairs = robot.select_pairs(pairs)
        missing = [
            "-".join(p) for p in self.pairs if "-".join(p) not in by_pair and not is_scene_pair(p)
        ]
        if missing:
            raise ValueError(f"no DLNet model for pair(s) {missing} of robot {robot.name!r}")
        self.exact_pairs = tuple(p for p in self.pairs if "-".join(p) not in by_pair)
        """The scene's pairs without a model: GJK checks them in every state."""
        self.models = tuple(by_pair["-".join(p)] for p in self.pairs if p not in self.exact_pairs)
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
        """The models shipped with the package (`dlgjk_jax/models/`), verified on load;
        with a scene, the robot's own models for its arm pairs and GJK for the scene's."""
        paths = [(model_path(robot, p), p) for p in robot.pairs if not is_scene_pair(p)]
        return cls(robot, [load_model(path, robot, p) for path, p in paths])

    @classmethod
    def from_files(cls, robot: Robot, paths, *, trust: str = "certified") -> "DLGJK":
        """A checker from `.dlnet` files (one per pair; see `__init__` for `trust`)."""
        return cls(robot, [load_model(p, robot) for p in paths], trust=trust)

    def _first_level_impl(self, q: jax.Array) -> jax.Array:
        """(N, n_joints) -> (N, n_pairs) bool at risk (GJK needed)."""
        risks = []
        models = iter(self.models)
        for pair in self.pairs:
            if pair in self.exact_pairs:  # no model: always at risk
                risks.append(jnp.ones(q.shape[0], bool))
                continue
            m = next(models)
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
        """(N, n_joints) validated float32 -> (N, n_pairs) bool, in chunks padded by
        `batching.padded_chunks` (a fixed set of compilations)."""
        out = []
        for start, stop, size in padded_chunks(len(flat), FIRST_LEVEL_CHUNK):
            padded = np.empty((size, self.robot.n_joints), np.float32)
            padded[: stop - start] = flat[start:stop]
            padded[stop - start :] = robot_home(self.robot)
            out.append(np.asarray(self._first_level(jnp.asarray(padded)))[: stop - start])
        return np.concatenate(out)[: len(flat)]

    def check(self, q, *, on_invalid: str = "raise", progress: bool = False) -> CascadeResult:
        """Check a batch of configurations (Algorithm 2).

        Args:
          q: (..., n_joints) joint values, SI units.
          on_invalid: `"raise"` or `"collision"` (see `checking.limits.validate_q`).
          progress: progress bars (stderr) over each pair's GJK chunks.

        Returns:
          `CascadeResult` with leading shape `q.shape[:-1]`; its verdicts equal
          `exact_check`'s.
        """
        arr = validate_q(self.robot, q, on_invalid=on_invalid).astype(np.float32)
        res = self.check_validated(arr.reshape(-1, self.robot.n_joints), progress=progress)
        batch = arr.shape[:-1]
        per_state = ("collision", "distance", "pair_collision", "pair_distance", "converged")
        return res._replace(
            **{f: getattr(res, f).reshape(batch + getattr(res, f).shape[1:]) for f in per_state},
            at_risk=res.at_risk.reshape(batch + res.at_risk.shape[1:]),
        )

    def check_validated(self, flat: np.ndarray, *, progress: bool = False) -> CascadeResult:
        """`check` of (N, n_joints) float32 states already through `validate_q` (the
        package's callers that validated once: `check_paths`); an invalid state is
        still at risk and a collision."""
        n, n_pairs = len(flat), len(self.pairs)
        risk = self._risk(flat)
        pair_collision = np.zeros((n, n_pairs), bool)
        pair_distance = np.full((n, n_pairs), np.inf, np.float32)
        converged = np.ones(n, bool)
        for p, pair in enumerate(self.pairs):
            idx = np.flatnonzero(risk[:, p])
            if len(idx) == 0:
                continue
            res = exact_check_validated(
                self.robot,
                flat[idx],
                pairs=(pair,),
                progress=progress and f"GJK {'-'.join(pair)}",
            )
            pair_collision[idx, p] = res.collision
            pair_distance[idx, p] = res.distance
            converged[idx] &= res.converged
        return CascadeResult(
            collision=pair_collision.any(-1),
            distance=pair_distance.min(-1),
            pair_collision=pair_collision,
            pair_distance=pair_distance,
            converged=converged,
            gjk_calls=risk.sum(0),
            at_risk=risk,
            certified=self.certified,
        )
