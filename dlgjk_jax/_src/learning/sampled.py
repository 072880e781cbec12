"""DLNet for arm pairs moved by many joints: sampled training, a statistical bound.

The paper's DLNet sees three reduced coordinates and its K is certified over an
exhaustive grid (`model_file.py`, `threshold.py`). An arm pair of a URDF robot is moved by
all the joints above its colliders (Baxter's left-right pair: 14), and a grid over
them is out of reach. Here the network's input is those joints' values, normalised to
[-1, 1] over `Robot.sample_range`, and three independent uniform samples do the rest:

1. train: labels from `exact_check` (free or not), DLNet fitted as in `dlnet.train`;
2. calibrate: K = the largest logit of a not-free calibration state (the paper's K
   selection, on a sample), raised by `TAIL_SCALES` times the scale of those logits'
   upper tail (`tail_scale`) and the slack `threshold.GATE_SLACK_LOGIT`: the maximum of
   a sample is exceeded by about one fresh state in as many as were sampled, and the
   raise makes that rare;
3. hold out: N states never used for fitting or for K. If none of them is not-free
   with a logit above K, the false-"free" rate of the gate is below 3/N with 95 %
   confidence (the rule of three: (1 - 3/N)^N < e^-3 < 0.05); with k > 0 such states
   the bound is the one-sided 95 % Clopper-Pearson bound. Either way it is a
   **statistical** bound on uniformly drawn configurations, not the certified,
   every-configuration guarantee of `four_arm`'s models: the model metadata says so
   (`mode = "sampled"`, `statistical_bound`), and `check_statistical` names it.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .._version import __version__
from ..checking.exact import exact_check
from ..checking.limits import invalid_values, robot_home, validate_q
from ..files import atomic_path
from ..robots.types import Robot
from .dlnet import Normaliser, TrainConfig, evaluate, train
from .model_file import PairModel, trained_for
from .threshold import GATE_SLACK_LOGIT

SAMPLED_HIDDEN = (64, 64, 16)
"""Default hidden layers for joint-space inputs (the paper's 12:24:6 is for three)."""
SAMPLED_CONFIG = TrainConfig(hidden=SAMPLED_HIDDEN, epochs=40, unsafe_weight=20.0, hard_rounds=3)
"""Training defaults of sampled models (`dlgjk train` on a URDF robot uses them too)."""
SAMPLED_STATES = {"train": 400_000, "calibrate": 400_000, "holdout": 200_000}
"""Default sizes of the three independent uniform samples of `fit_sampled_model`."""
CONFIDENCE = 0.95
TAIL_ORDER = 50
"""Order statistics of the unsafe calibration logits that estimate their tail scale."""
TAIL_SCALES = 4.0
"""K sits this many tail scales above the largest unsafe calibration logit. For an
exponential tail, a fresh unsafe state exceeds the maximum of n calibration ones with
probability ~1/n, and exceeds it by t scales with probability ~e^-t/n: 4 scales
divide the expected held-out false "free" count by ~55 (e^4)."""


def moving_joints(robot: Robot, pair) -> np.ndarray:
    """Indices of the joints that move the colliders of either arm of `pair`."""
    a, b = robot.pairs[robot.pair_index(pair)]
    moves = robot.arm_joints()
    return np.flatnonzero(moves[robot.arm_index(a)] | moves[robot.arm_index(b)])


def sample_states(robot: Robot, pair, n: int, seed: int) -> np.ndarray:
    """(n, n_joints) uniform states over the pair's joints (`sample_range`), the other
    joints at mid-range; float32."""

    rng = np.random.default_rng(seed)
    q = np.tile(robot_home(robot, np.float64), (n, 1))
    joints = moving_joints(robot, pair)
    lower, upper = robot.sample_range
    q[:, joints] = rng.uniform(lower[joints], upper[joints], (n, len(joints)))
    return q.astype(np.float32)


def tail_scale(unsafe_logits: np.ndarray, k: int = TAIL_ORDER) -> float:
    """Scale (logits) of the upper tail of the unsafe calibration logits: the mean
    excess of the k largest over the (k+1)-th (the maximum-likelihood scale of an
    exponential tail above it; +inf with fewer than two values, which puts K at +inf:
    every state goes to GJK)."""
    top = np.sort(np.asarray(unsafe_logits, np.float64))[::-1]
    k = min(k, len(top) - 1)
    if k < 1 or not np.all(np.isfinite(top[: k + 1])):
        return float("inf")  # no tail to measure: K at +inf, every state at risk
    return float(np.mean(top[:k] - top[k]))


def false_free_bound(false_free: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided upper confidence bound on a rate from `false_free` events in n trials:
    3/n for none (rule of three), else Clopper-Pearson."""
    if false_free == 0:
        return 3.0 / n
    from scipy.stats import beta

    return float(beta.ppf(confidence, false_free + 1, n - false_free))


def _inputs(model_meta: dict, q: np.ndarray) -> np.ndarray:
    joints = np.asarray(model_meta["joint_index"])
    n = model_meta["normaliser"]
    norm = Normaliser(tuple(n["center"]), tuple(n["half_range"]))
    return norm(np.asarray(q, np.float32)[..., joints]).astype(np.float32)


def sampled_logits(model: PairModel, q: np.ndarray) -> np.ndarray:
    """(N,) float32 logits of p_free for (N, n_joints) states."""
    return evaluate(model.params, _inputs(model.metadata, q), model.hidden)


def fit_sampled_model(
    robot: Robot,
    pair,
    *,
    train_states: int = SAMPLED_STATES["train"],
    calibrate_states: int = SAMPLED_STATES["calibrate"],
    holdout_states: int = SAMPLED_STATES["holdout"],
    cfg: TrainConfig = SAMPLED_CONFIG,
    seed: int = 0,
    progress: bool = True,
) -> PairModel:
    """Train DLNet on sampled states of a pair, select K, measure the held-out bound.

    Returns:
      A `PairModel` (mode "sampled"); `metadata["statistical_bound"]` holds the
      held-out count, false "free" count and the 95 % upper bound on their rate, and
      `metadata["threshold"]` K, K_min (calibration) and P on the held-out sample.
    """
    a, b = robot.pairs[robot.pair_index(pair)]
    meta = _sampled_metadata(robot, (a, b), cfg)
    sizes = {"train": train_states, "calibrate": calibrate_states, "holdout": holdout_states}
    start = time.perf_counter()
    sets = {
        name: _labelled_sample(robot, (a, b), n, seed + 1000 * (k + 1), progress and name)
        for k, (name, n) in enumerate(sizes.items())
    }
    label_s = time.perf_counter() - start
    x_train = _inputs(meta, sets["train"][0])
    params, losses, seconds, _ = train(x_train, sets["train"][1], cfg, progress=progress)
    model = PairModel(params=params, metadata=meta)
    meta.update(_sampled_threshold(model, sets["calibrate"], sets["holdout"]))
    meta.update(
        {
            "samples": {**sizes, "seed": seed, "labelling_s": label_s},
            "loss_curve": [float(v) for v in losses],
            "training": {"seconds": seconds, "epochs": cfg.epochs, "lr": cfg.learning_rate},
        }
    )
    return PairModel(params=params, metadata=meta)


def _sampled_metadata(robot: Robot, pair: tuple[str, str], cfg: TrainConfig) -> dict:
    """A sampled model's robot, pair, network, joint inputs and their normaliser."""

    joints = moving_joints(robot, pair)
    lower, upper = robot.sample_range
    center, half = (lower + upper) / 2, np.maximum((upper - lower) / 2, 1e-12)
    return {
        "robot": robot.name,
        "robot_fingerprint": robot.fingerprint,
        "pair": "-".join(pair),
        "mode": "sampled",
        "hidden": list(cfg.hidden),
        "n_inputs": int(len(joints)),
        "joints": [robot.joint_names[j] for j in joints],
        "joint_index": [int(j) for j in joints],
        "normaliser": {
            "center": [float(v) for v in center[joints]],
            "half_range": [float(v) for v in half[joints]],
        },
        "margin_m": 0.0,
        "dlgjk_version": __version__,
    }


def _labelled_sample(robot: Robot, pair, n: int, seed: int, progress):
    """(q (n, n_joints), free (n,) bool): `sample_states` labelled by `exact_check`;
    `progress`: False or the name of the sample."""
    q = sample_states(robot, pair, n, seed)
    label = progress and f"label {progress}"
    return q, ~exact_check(robot, q, pairs=(tuple(pair),), progress=label).collision


def _sampled_threshold(model: PairModel, calibrate, holdout) -> dict:
    """K from the calibration sample (largest unsafe logit plus `TAIL_SCALES` tail
    scales), and the false "free" count and its 95 % bound on the held-out sample."""
    q_c, free_c = calibrate
    unsafe_cal = np.asarray(sampled_logits(model, q_c)[~free_c], np.float64)
    logit_k_min = float(unsafe_cal.max()) if len(unsafe_cal) else -np.inf
    tail = tail_scale(unsafe_cal)
    # too few unsafe calibration states to measure a tail: K = +inf (all at risk)
    logit_k = np.inf if np.isinf(tail) else logit_k_min + TAIL_SCALES * tail + GATE_SLACK_LOGIT
    q_h, free_h = holdout
    logits_h = sampled_logits(model, q_h)
    false_free = int(np.sum(~free_h & (logits_h > logit_k)))
    return {
        "threshold": {
            "logit_k_min": logit_k_min,
            "tail_scale_logit": tail,
            "logit_k": logit_k,
            "k_min": float(1 / (1 + np.exp(-logit_k_min))),
            "k": float(1 / (1 + np.exp(-logit_k))),
            "p": float(np.mean(logits_h <= logit_k)),
            "p_unsafe": float(np.mean(~free_h)),
        },
        "statistical_bound": {
            "kind": "statistical (uniform held-out sample), not certified",
            "holdout_states": int(len(q_h)),
            "false_free": false_free,
            "confidence": CONFIDENCE,
            "false_free_rate_upper": false_free_bound(false_free, len(q_h)),
        },
    }


def build_sampled_dataset(robot: Robot, pair, n: int, out_dir, *, seed: int = 0, progress=True):
    """Label n uniform states of a pair (`sample_states`) with `exact_check` and write
    `OUT/ROBOT_PAIR_sampled.npz`: `q` (n, n_joints) float32 SI, `collision` (n,) bool,
    `distance` (n,) float32 metres, `metadata` (JSON: robot, fingerprint, pair, seed,
    joints sampled, SHA-256 of the arrays).

    Returns:
      A summary dict (path, pair, states, collision_fraction, states_per_s).
    """
    import hashlib
    import json
    import pathlib

    a, b = robot.pairs[robot.pair_index(pair)]
    q = sample_states(robot, pair, n, seed)
    start = time.perf_counter()
    res = exact_check(robot, q, pairs=((a, b),), progress=progress and "sampled dataset")
    seconds = time.perf_counter() - start
    arrays = {"q": q, "collision": res.collision, "distance": res.distance.astype(np.float32)}
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(v).tobytes() for v in arrays.values()))
    meta = {
        "kind": "sampled",
        "robot": robot.name,
        "robot_fingerprint": robot.fingerprint,
        "pair": f"{a}-{b}",
        "seed": seed,
        "joints": [robot.joint_names[j] for j in moving_joints(robot, pair)],
        "states": n,
        "collision_fraction": float(np.mean(res.collision)),
        "wall_time_s": seconds,
        "sha256": digest.hexdigest(),
    }
    path = pathlib.Path(out_dir) / f"{robot.name}_{a}-{b}_sampled.npz"
    with atomic_path(path) as tmp, open(tmp, "wb") as f:  # never a torn file
        np.savez(f, **arrays, metadata=json.dumps(meta))
    return {
        "path": str(path),
        "pair": meta["pair"],
        "states": n,
        "collision_fraction": meta["collision_fraction"],
        "states_per_s": n / seconds,
    }


class StatisticalResult(NamedTuple):
    """Verdicts of `check_statistical`; a "free" here carries the models' statistical
    bound only."""

    collision: np.ndarray
    """(S,) bool."""
    at_risk: np.ndarray
    """(S, n_models) bool, the gate's decision per model (True: GJK was run)."""


def check_statistical(robot: Robot, models, q, *, on_invalid: str = "raise"):
    """Two-level check with sampled models: GJK (`exact_check`) only where some pair's
    gate says "at risk" (logit <= K) or the state is invalid.

    A "free" verdict here is as good as the models' statistical bound
    (`metadata["statistical_bound"]`), not certified: use `exact_check` where every
    verdict must be exact.

    Args:
      robot: the robot the models were trained for (checked by fingerprint).
      models: `PairModel`s with mode "sampled", at most one per arm pair. The pairs of
        `robot.pairs` without a model (a whole robot's body pairs, say) are checked
        by GJK in every valid state: nothing the robot checks goes unchecked.
      q: (S, n_joints) joint values, SI units.

    Returns:
      `StatisticalResult` (collision, at_risk).
    """
    q = validate_q(robot, q, on_invalid=on_invalid).reshape(-1, robot.n_joints)
    valid = np.asarray(~invalid_values(robot, q).any(-1))  # continuous joints wrapped by now
    collision = ~valid
    at_risk = np.zeros((len(q), len(models)), bool)
    for m, model in enumerate(models):
        meta = model.metadata
        if meta.get("mode") != "sampled" or not trained_for(meta, robot):
            raise ValueError(
                f"model for {meta['robot']!r} {meta['pair']}: not a sampled model of this robot"
            )
        risk = ~valid | (sampled_logits(model, np.where(valid[:, None], q, 0)) <= model.logit_k)
        at_risk[:, m] = risk
        idx = np.flatnonzero(risk & valid)
        if len(idx):
            pair = (tuple(meta["pair"].split("-")),)
            collision[idx] |= exact_check(robot, q[idx], pairs=pair).collision
    modelled = {tuple(m.metadata["pair"].split("-")) for m in models}
    rest = tuple(p for p in robot.pairs if p not in modelled)
    idx = np.flatnonzero(valid)
    if rest and len(idx):
        collision[idx] |= exact_check(robot, q[idx], pairs=rest).collision
    return StatisticalResult(collision, at_risk)
