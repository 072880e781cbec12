"""A grid model's training, threshold and verification: `fit_pair_model` trains DLNet on a
DL-Train dataset and selects K (`threshold_metadata`, the one rule, also used to
relabel a file), and `verify_model` re-checks a model over its whole grid and off the
grid, trusting none of its stored figures (`model_file` holds the file format)."""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import numpy as np

from .._version import __version__
from ..checking.exact import exact_check
from ..robots.types import Robot
from .dlnet import Normaliser, TrainConfig, dense_layers, evaluate, train
from .model_file import PairModel, grid_axes, pair_logits, snap_to_grid
from .reduction import configuration_from_reduced, pair_joints, reduced_coordinates
from .threshold import (
    bisect_k_min,
    certified_margin,
    gate_curve,
    grid_input_error,
    logit_error_bound,
    rounding_slack,
    select_threshold,
)


def fit_pair_model(
    robot: Robot, dataset, cfg=None, *, mode: str = "certified", progress: bool = True
) -> PairModel:
    """Train a pair's DLNet on its DL-Train dataset and select its threshold.

    Args:
      robot: the robot the dataset was built for.
      dataset: a DL-Train `dataset.Dataset`.
      cfg: `dlnet.TrainConfig` (default settings if None).
      mode: `"certified"` (labels free only beyond the margin delta, network on
        grid-rounded inputs: "no risk" implies free for every configuration) or
        `"paper"` (margin 0, no rounding: the guarantee holds on grid states).

    Returns:
      The `PairModel`, with K_min, K, P, P_unsafe, the loss curve and the P/K curve
      in its metadata.
    """

    if mode not in ("certified", "paper"):
        raise ValueError(f"mode must be 'certified' or 'paper', got {mode!r}")
    if dataset.grid.kind != "dl-train":
        raise ValueError(
            f"{dataset.path}: DLNet trains on DL-Train datasets, not {dataset.grid.kind}"
        )
    cfg = cfg or TrainConfig()
    margin = certified_margin(robot, dataset.grid) if mode == "certified" else 0.0
    free = dataset.free(margin).reshape(-1)
    norm = Normaliser.from_grid(dataset.grid)
    params, losses, seconds, rounds = train(norm(dataset.reduced()), free, cfg, progress=progress)
    meta = {
        "robot": robot.name,
        "robot_fingerprint": robot.fingerprint,
        "pair": dataset.metadata["pair"],
        "hidden": list(cfg.hidden),
        "normaliser": {"center": list(norm.center), "half_range": list(norm.half_range)},
        "grid": dataset.metadata["grid"],
        "mode": mode,
        **threshold_metadata(robot, dataset, params, cfg.hidden, mode),
        "loss_curve": losses.tolist(),
        "training": {
            **dataclasses.asdict(cfg),
            "seconds": seconds,
            "states": int(dataset.grid.size),
            "hard_rounds_effect": rounds,
        },
        "dlgjk_version": __version__,
    }
    return PairModel(params=params, metadata=meta)


def threshold_metadata(robot: Robot, dataset, params, hidden, mode: str) -> dict:
    """The labels' and threshold's part of a grid model's metadata, for a network on
    its DL-Train dataset: the margin (`threshold.certified_margin` in certified mode,
    0 in paper mode), K_min, K (K_min + the proven rounding slack), P, P_unsafe, the
    paper's bisection, the P/K curve and the dataset's digests.

    Args:
      robot: the robot the dataset was built for.
      dataset: a DL-Train `dataset.Dataset`.
      params: the network's Flax parameters; hidden: its hidden widths.
      mode: `"certified"` or `"paper"`.

    Returns:
      dict with `margin_m`, `threshold`, `k_min_bisection`, `logit_k_min_bisection`,
      `gate_curve` and `dataset_sha256`.
    """

    margin = certified_margin(robot, dataset.grid) if mode == "certified" else 0.0
    free = dataset.free(margin).reshape(-1)
    norm = Normaliser.from_grid(dataset.grid)
    logits = evaluate(params, norm(dataset.reduced()), tuple(hidden), backend="jax")
    grid = dataset.metadata["grid"]
    sel = select_threshold(logits, free, functools.partial(_rounding_slack, params, grid, norm))
    bisected = bisect_k_min(logits, free)
    return {
        "margin_m": margin,
        "threshold": sel,
        "k_min_bisection": float(1 / (1 + np.exp(-bisected))),
        "logit_k_min_bisection": float(bisected),
        "gate_curve": gate_curve(logits, free, dataset.distance.reshape(-1)),
        "dataset_sha256": dataset.metadata["sha256"],
    }


def _rounding_slack(params, grid: dict, norm: Normaliser, logit_k_min: float) -> float:
    """`threshold.rounding_slack` of a network over its DL-Train grid (metadata dict)."""

    axes = grid["axes"]
    lower, step = [a["lower"] for a in axes], [a["step"] for a in axes]
    top = [a["count"] - 1 for a in axes]
    layers = dense_layers(params)
    return rounding_slack(layers, lower, step, top, norm.center, norm.half_range, logit_k_min)


def model_rounding_slack(model: PairModel) -> float:
    """The proven rounding slack of a grid model's network over its grid, recomputed
    from its weights and K_min (a few seconds per 13-million-state grid)."""
    threshold = model.metadata["threshold"]
    return _rounding_slack(
        model.params, model.metadata["grid"], model.normaliser, threshold["logit_k_min"]
    )


def _worst_unsafe_logit(model: PairModel, reduced: np.ndarray) -> float:
    """The largest logit any float32 evaluation can give an unsafe grid state: over the
    (N, 3) reduced coordinates of the unsafe states, max of the float64 network plus
    its rounding bound (`threshold.logit_error_bound`); -inf for none. K covers float32
    rounding in every evaluation order iff it is at least this (by the labels, without
    trusting the stored K_min)."""

    if len(reduced) == 0:
        return -np.inf
    lower, step, top = grid_axes(model)
    norm = model.normaliser
    x = norm(snap_to_grid(model, np.asarray(reduced, np.float64)))  # exact grid inputs
    error = grid_input_error(lower, step, top, norm.center, norm.half_range)
    bound, logits = logit_error_bound(dense_layers(model.params), x, error)
    return float(np.max(logits + bound))


class VerifyReport(NamedTuple):
    """Counts of `verify_model` (`._asdict()` for JSON). A "false free" is a state the
    model judged "no risk" that is not free (grid: by the dataset with the model's
    margin; off the grid: by `exact_check`)."""

    pair: str
    mode: str
    grid_states: int
    grid_no_risk: int
    grid_false_free: int
    grid_p: float
    """Fraction of grid states sent to GJK."""
    uniform_states: int
    uniform_no_risk: int
    uniform_false_free: int
    uniform_min_distance_no_risk_m: float | None
    near_contact_states: int
    near_contact_no_risk: int
    near_contact_false_free: int
    near_contact_min_distance_no_risk_m: float | None
    false_free: int
    """Sum of the three false-"free" counts."""
    rounding_slack: float
    """How far above K_min a float32 evaluation in any order can lift an unsafe grid
    state (logit): the largest float64 logit plus rounding bound over the states the
    dataset labels unsafe, less K_min."""
    rounding_slack_ok: bool
    """K is at least K_min plus that slack: no float32 evaluation passes an unsafe
    grid state."""
    ok: bool
    """No false "free" anywhere, and K covers the rounding slack."""


def verify_model(
    robot: Robot, model: PairModel, dataset, *, samples: int = 100_000, seed: int = 0
) -> VerifyReport:
    """Re-check a model's verdicts over the whole DL-Train grid and off the grid.

    1. Grid: every state judged "no risk" (logit > logit_k) must be free by the
       dataset with the model's margin.
    2. Off the grid (certified mode's claim): `samples` uniform random configurations
       within the joint limits, and `samples` configurations near the "no risk"
       states closest to contact (each reduced coordinate moved uniformly within
       half a step, lifts placed at random), are checked with `exact_check`; none
       judged "no risk" may collide.

    Returns:
      `VerifyReport`; `ok` is True only when no false "free" verdict was found
      anywhere (a paper-mode model fails off the grid).
    """

    grid = dataset.grid
    margin = model.metadata["margin_m"]
    free = dataset.free(margin).reshape(-1)
    reduced = dataset.grid.reduced(np.arange(grid.size))
    logits = pair_logits(model, reduced)
    no_risk = logits > model.logit_k
    out = {
        "pair": model.metadata["pair"],
        "mode": model.metadata["mode"],
        "grid_states": int(grid.size),
        "grid_no_risk": int(no_risk.sum()),
        "grid_false_free": int((no_risk & ~free).sum()),
        "grid_p": float(1 - no_risk.mean()),
    }
    rng = np.random.default_rng(seed)
    pairs = [grid.pair]
    q_uniform = rng.uniform(robot.lower, robot.upper, (samples, robot.n_joints))
    # Near contact: the "no risk" states with the smallest distances, moved off-grid.
    dist = dataset.distance.reshape(-1).astype(np.float64)
    closest = np.flatnonzero(no_risk)[np.argsort(dist[no_risk])[:samples]]
    steps = np.array([a.step for a in grid.axes])
    near = reduced[rng.choice(closest, samples)] + rng.uniform(-0.5, 0.5, (samples, 3)) * steps
    q_near = configuration_from_reduced(robot, grid.pair, near)
    la, _, lb, _ = pair_joints(robot, grid.pair)
    room = np.minimum(robot.upper[la] - q_near[:, la], robot.upper[lb] - q_near[:, lb])
    shift = rng.uniform(0, 1, samples) * np.maximum(room, 0)
    q_near[:, la] += shift
    q_near[:, lb] += shift
    lo, hi = robot.lower, robot.upper
    inside = np.all((q_near >= lo) & (q_near <= hi), axis=1)
    q_near = q_near[inside]
    for name, q in (("uniform", q_uniform), ("near_contact", q_near)):
        q32 = q.astype(np.float32)
        judged = pair_logits(model, reduced_coordinates(robot, grid.pair, q32)) > model.logit_k
        res = exact_check(robot, q32, pairs=pairs)
        out[f"{name}_states"] = int(len(q))
        out[f"{name}_no_risk"] = int(judged.sum())
        out[f"{name}_false_free"] = int((judged & res.collision).sum())
        out[f"{name}_min_distance_no_risk_m"] = (
            float(res.distance[judged].min()) if judged.any() else None
        )
    out["false_free"] = (
        out["grid_false_free"] + out["uniform_false_free"] + out["near_contact_false_free"]
    )
    worst = _worst_unsafe_logit(model, reduced[~free])
    threshold = model.metadata["threshold"]
    out["rounding_slack"] = worst - threshold["logit_k_min"]
    out["rounding_slack_ok"] = bool(worst <= threshold["logit_k"])
    # any false "free", on the grid or off it, or a K below the rounding slack, fails
    out["ok"] = out["false_free"] == 0 and out["rounding_slack_ok"]
    return VerifyReport(**out)
