"""Trained first levels: a pair's DLNet parameters with everything needed to trust them.

A model file is one msgpack document (`flax.serialization`) holding the Flax
parameters (as `flax.serialization.to_bytes`), a JSON metadata string (robot
fingerprint, pair, topology, input normalisation, K_min, the chosen K, margin,
grid, P, P_unsafe, loss curve, package version) and a SHA-256 over both. Loading
checks the checksum, the format, the robot's fingerprint and the pair, and fails
with a message that says which.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import pathlib
from typing import NamedTuple

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np

from ..files import unknown_key_hint
from ..robots.types import Robot
from .dlnet import Normaliser, init_params
from .grids import snap_to_axes
from .threshold import MARGIN_ATOL_M, certified_margin

FORMAT = "dlgjk-dlnet"
FORMAT_VERSION = 1
MODELS_DIR = pathlib.Path(__file__).parent / "models"


class ModelError(ValueError):
    """A model file is missing, corrupted, or belongs to another robot or pair."""


@dataclasses.dataclass(frozen=True)
class PairModel:
    """A trained DLNet for one arm pair and its verified threshold."""

    params: dict
    metadata: dict

    @property
    def pair(self) -> tuple[str, str]:
        return tuple(self.metadata["pair"].split("-"))

    @property
    def hidden(self) -> tuple[int, ...]:
        return tuple(self.metadata["hidden"])

    @property
    def normaliser(self) -> Normaliser:
        n = self.metadata["normaliser"]
        return Normaliser(tuple(n["center"]), tuple(n["half_range"]))

    @property
    def logit_k(self) -> float:
        """Chosen threshold as a logit: "no risk" iff logit(p_free) > logit_k."""
        return float(self.metadata["threshold"]["logit_k"])

    @property
    def rounded(self) -> bool:
        """Certified mode: the network sees reduced coordinates rounded to the grid."""
        return self.metadata["mode"] == "certified"


REQUIRED_METADATA = {
    "robot": str,
    "robot_fingerprint": str,
    "pair": str,
    "mode": str,
    "hidden": list,
    "normaliser": dict,
    "threshold": dict,
}
"""Metadata fields every model file holds, with their JSON types."""
REQUIRED_BY_MODE: dict[str, dict[str, type]] = {
    "certified": {"grid": dict, "margin_m": float},
    "paper": {"grid": dict},
    "sampled": {"joint_index": list, "statistical_bound": dict},
}
"""Further fields by `mode`."""
OPTIONAL_METADATA = (
    "n_inputs",
    "joints",
    "joint_index",
    "margin_m",
    "k_min_bisection",
    "logit_k_min_bisection",
    "gate_curve",
    "loss_curve",
    "training",
    "samples",
    "statistical_bound",
    "dataset_sha256",
    "dlgjk_version",
)
"""Metadata fields a model file may also hold (any other is refused: a misspelled
field would otherwise be ignored)."""


def _check_metadata(meta, path: pathlib.Path) -> None:
    """Raise ModelError naming the first missing or mistyped metadata field."""
    if not isinstance(meta, dict):
        raise ModelError(f"{path}: metadata is not a JSON object")
    mode = meta.get("mode")
    if mode not in REQUIRED_BY_MODE:
        raise ModelError(f"{path}: metadata.mode: unknown mode {mode!r}")
    fields = {**REQUIRED_METADATA, **REQUIRED_BY_MODE[mode]}
    known = (*fields, *OPTIONAL_METADATA)
    for key in meta:
        if key not in known:
            hint = unknown_key_hint(key, known)
            raise ModelError(f"{path}: metadata.{key}: unknown field{hint}")
    for key, kind in fields.items():
        value = meta.get(key)
        ok = isinstance(value, kind) and not isinstance(value, bool)
        if kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not ok:
            raise ModelError(
                f"{path}: metadata.{key}: missing or not a {kind.__name__} (got {value!r:.40})"
            )
    if not all(isinstance(h, int) and h > 0 for h in meta["hidden"]):
        raise ModelError(f"{path}: metadata.hidden: expected positive layer sizes")
    if not isinstance(meta["threshold"].get("logit_k"), (int, float)):
        raise ModelError(f"{path}: metadata.threshold.logit_k: missing or not a number")
    if mode in ("certified", "paper"):
        _check_grid_inputs(meta, path)
        _check_rounding_slack(meta["threshold"], path)
    norm = meta["normaliser"]
    if not all(isinstance(norm.get(k), list) for k in ("center", "half_range")):
        raise ModelError(f"{path}: metadata.normaliser: needs center and half_range lists")


def _check_grid_inputs(meta: dict, path: pathlib.Path) -> None:
    """A grid model's grid axes are finite with steps > 0, and its normaliser is the
    one of that grid (`Normaliser.from_grid`, so every grid input lies in [-1, 1], as
    the rounding bound of `threshold` assumes); raise ModelError naming the field."""
    axes = meta["grid"].get("axes")
    if not isinstance(axes, list) or len(axes) != 3:
        raise ModelError(f"{path}: metadata.grid.axes: expected three axes")
    for k, a in enumerate(axes):
        ok = isinstance(a, dict) and all(
            isinstance(a.get(f), (int, float)) and not isinstance(a.get(f), bool)
            for f in ("lower", "step", "count")
        )
        if not ok or not (np.isfinite(a["lower"]) and np.isfinite(a["step"]) and a["step"] > 0):
            raise ModelError(f"{path}: metadata.grid.axes[{k}]: needs finite lower, step > 0")
        if not (isinstance(a["count"], int) and a["count"] >= 1):
            raise ModelError(f"{path}: metadata.grid.axes[{k}].count: not an integer >= 1")
    norm = meta["normaliser"]
    values = np.asarray([*norm["center"], *norm["half_range"]], dtype=object)
    if len(values) != 6 or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in values
    ):
        raise ModelError(f"{path}: metadata.normaliser: needs three finite centres and ranges")
    lower = np.array([a["lower"] for a in axes], float)
    upper = lower + np.array([(a["count"] - 1) * a["step"] for a in axes], float)
    want = ((lower + upper) / 2, np.maximum((upper - lower) / 2, 1e-12))
    got = (np.asarray(norm["center"], float), np.asarray(norm["half_range"], float))
    if not all(np.allclose(g, w, rtol=1e-9, atol=1e-12) for g, w in zip(got, want, strict=True)):
        raise ModelError(f"{path}: metadata.normaliser: does not map the model's grid to [-1, 1]")


def _check_rounding_slack(threshold: dict, path: pathlib.Path) -> None:
    """A grid model's K must sit its proven float32 rounding slack above K_min
    (`threshold` module docstring); raise ModelError naming the field otherwise."""
    slack, k_min = threshold.get("rounding_slack"), threshold.get("logit_k_min")
    if not isinstance(slack, (int, float)) or isinstance(slack, bool) or not slack >= 0:
        raise ModelError(
            f"{path}: metadata.threshold.rounding_slack: missing or not a number >= 0 (a "
            f"model from before float32 rounding was bounded): retrain it with `dlgjk train`"
        )
    if not isinstance(k_min, (int, float)) or not threshold["logit_k"] >= k_min + slack:
        raise ModelError(
            f"{path}: metadata.threshold.logit_k: {threshold['logit_k']!r} is not at least "
            f"logit_k_min {k_min!r} + rounding_slack {slack!r}: float32 rounding could pass "
            f"an unsafe state"
        )


def _digest(params_bytes: bytes, meta_json: str) -> str:
    return hashlib.sha256(params_bytes + meta_json.encode()).hexdigest()


def save_model(model: PairModel, path) -> pathlib.Path:
    """Write a model file (msgpack, see module docstring), atomically: a reader or a
    killed writer sees the old file or the complete new one (`files.atomic_write`)."""
    from ..files import atomic_write

    path = pathlib.Path(path)
    params_bytes = flax.serialization.to_bytes(model.params)
    meta_json = json.dumps(model.metadata, sort_keys=True)
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "metadata": meta_json,
        "params": params_bytes,
        "sha256": _digest(params_bytes, meta_json),
    }
    return atomic_write(path, flax.serialization.msgpack_serialize(doc))


def model_path(robot: Robot, pair) -> pathlib.Path:
    """The shipped model of a pair: `dlgjk_jax/models/ROBOT_PAIR.dlnet`."""
    a, b = robot.pairs[robot.pair_index(pair)]
    return MODELS_DIR / f"{robot.name}_{a}-{b}.dlnet"


def load_model(path, robot: Robot | None = None, pair=None) -> PairModel:
    """Read and verify a model file.

    Args:
      path: the `.dlnet` file.
      robot: if given, the model must have been trained for this robot (fingerprint).
      pair: if given, the model must be for this arm pair.

    Raises:
      ModelError: missing or corrupted file, wrong robot or wrong pair.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    try:
        doc = flax.serialization.msgpack_restore(path.read_bytes())
        meta_json, params_bytes = doc["metadata"], doc["params"]
        ok = doc["format"] == FORMAT and doc["format_version"] == FORMAT_VERSION
    except Exception as err:  # msgpack damage, missing keys
        raise ModelError(
            f"{path}: not a readable model file ({type(err).__name__}: {err})"
        ) from err
    if not ok:
        version = doc.get("format_version")
        if doc.get("format") == FORMAT and isinstance(version, int) and version > FORMAT_VERSION:
            raise ModelError(
                f"{path}: format version {version} is newer than this dlgjk_jax reads "
                f"({FORMAT_VERSION}): upgrade dlgjk_jax"
            )
        raise ModelError(f"{path}: not a {FORMAT} v{FORMAT_VERSION} file")
    if not isinstance(meta_json, str) or not isinstance(params_bytes, bytes):
        raise ModelError(f"{path}: not a readable model file (metadata or params of wrong type)")
    if _digest(params_bytes, meta_json) != doc.get("sha256"):
        raise ModelError(f"{path}: checksum mismatch: the file is corrupted")
    try:
        meta = json.loads(meta_json)
    except json.JSONDecodeError as err:
        raise ModelError(f"{path}: metadata is not valid JSON: {err}") from None
    _check_metadata(meta, path)
    if robot is not None and meta["robot_fingerprint"] != robot.fingerprint:
        raise ModelError(
            f"{path}: trained for robot {meta['robot']!r} (fingerprint "
            f"{meta['robot_fingerprint'][:12]}...), not for {robot.name!r} from {robot.source} "
            f"(fingerprint {robot.fingerprint[:12]}...): retrain with `dlgjk train`"
        )
    if pair is not None:
        want = "-".join(robot.pairs[robot.pair_index(pair)]) if robot else "-".join(pair)
        if meta["pair"] != want:
            raise ModelError(f"{path}: a model for pair {meta['pair']}, not {want}")
    hidden, n_inputs = tuple(meta["hidden"]), int(meta.get("n_inputs", 3))
    template = jax.eval_shape(lambda: init_params(hidden, n_inputs=n_inputs))  # no compute
    try:
        params = flax.serialization.from_bytes(template, params_bytes)
        shapes = jax.tree.map(lambda t, v: t.shape == np.shape(v), template, params)
        if not all(jax.tree.leaves(shapes)):
            raise ValueError("an array has the wrong shape")
    except Exception as err:
        raise ModelError(
            f"{path}: parameters do not match topology {meta['hidden']}: {err}"
        ) from err
    params = {
        "params": {
            k: {n: jnp.asarray(v) for n, v in layer.items()}
            for k, layer in params["params"].items()
        }
    }
    return PairModel(params=params, metadata=meta)


TRUST_LEVELS = ("certified", "grid-only")
"""What a first level may be trusted with: `"certified"` (the default: "no risk"
implies free for every configuration within the limits) or `"grid-only"` (also
paper-mode models, whose "no risk" is verified on the grid states only)."""


def require_trusted(model: PairModel, robot: Robot, trust: str = "certified") -> None:
    """Refuse a model that may not gate "free" verdicts of `robot` at level `trust`.

    The one rule for every checker that skips GJK on a model's word (`DLGJK`,
    `Guard`): the model was trained for this robot (fingerprint), is a grid model
    (not `"sampled"`), and, unless `trust="grid-only"`, is in certified mode with a
    margin no smaller than the certified margin of this robot's grid
    (`threshold.certified_margin`).

    Raises:
      ValueError: unknown `trust`.
      ModelError: the model fails the rule; the message says which part and how to
        opt in where opting in is possible.
    """
    from .grids import dl_train_grid

    if trust not in TRUST_LEVELS:
        raise ValueError(f"trust must be one of {TRUST_LEVELS}, got {trust!r}")
    meta = model.metadata
    name = f"model for {meta.get('robot')!r} pair {meta.get('pair')}"
    if meta.get("robot_fingerprint") != robot.fingerprint:
        raise ModelError(f"{name}: trained for another robot description than {robot.name!r}")
    mode = meta.get("mode")
    if mode == "certified":
        required = certified_margin(robot, dl_train_grid(robot, model.pair))
        if not float(meta.get("margin_m", -1.0)) >= required - MARGIN_ATOL_M:
            raise ModelError(
                f"{name}: certified mode with margin {meta.get('margin_m')!r} m, below the "
                f"certified margin {required:.6g} m of this robot's grid"
            )
        return
    if mode == "paper":
        if trust == "grid-only":
            return
        raise ModelError(
            f"{name}: a paper-mode model is verified on grid states only, and can call an "
            f"off-grid colliding state free; train a certified one (`dlgjk train`), or opt "
            f"in with trust='grid-only'"
        )
    raise ModelError(
        f"{name}: mode {mode!r} is not a grid model; sampled models give statistical "
        f"verdicts through `check_statistical`"
    )


def snap_to_grid(model: PairModel, reduced):
    """(..., 3) reduced coordinates -> the nearest DL-Train grid point's (certified
    mode) or unchanged (paper mode). NumPy or JAX arrays."""
    if not model.rounded:
        return reduced
    xp = jnp if not isinstance(reduced, np.ndarray) else np
    lower, step, top = (xp.asarray(a, reduced.dtype) for a in grid_axes(model))
    return snap_to_axes(reduced, lower, step, top)


def grid_axes(model: PairModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower, step, top), each (3,) float64: first value, step and last index of the
    model's DL-Train grid axes (from its metadata)."""
    axes = model.metadata["grid"]["axes"]
    lower = np.array([a["lower"] for a in axes], float)
    step = np.array([a["step"] for a in axes], float)
    top = np.array([a["count"] - 1 for a in axes], float)
    return lower, step, top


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
    from .._version import __version__
    from .dlnet import TrainConfig, train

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
    from .dlnet import evaluate
    from .threshold import bisect_k_min, gate_curve, select_threshold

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
    from .dlnet import dense_layers
    from .threshold import rounding_slack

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
    from .dlnet import dense_layers
    from .threshold import grid_input_error, logit_error_bound

    if len(reduced) == 0:
        return -np.inf
    lower, step, top = grid_axes(model)
    norm = model.normaliser
    x = norm(snap_to_grid(model, np.asarray(reduced, np.float64)))  # exact grid inputs
    error = grid_input_error(lower, step, top, norm.center, norm.half_range)
    bound, logits = logit_error_bound(dense_layers(model.params), x, error)
    return float(np.max(logits + bound))


def pair_logits(model: PairModel, reduced: np.ndarray) -> np.ndarray:
    """(N, 3) reduced coordinates (m, rad, rad) -> (N,) float32 logits of p_free, with
    the model's grid rounding (certified mode) and normalisation."""
    from .dlnet import evaluate

    x = model.normaliser(snap_to_grid(model, np.asarray(reduced, np.float64)))
    return evaluate(model.params, x.astype(np.float32), model.hidden)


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
    from ..checking.exact import exact_check
    from .reduction import configuration_from_reduced, pair_joints, reduced_coordinates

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
