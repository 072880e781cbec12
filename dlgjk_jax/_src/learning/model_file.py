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
import hashlib
import json
import pathlib

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np

from ..files import atomic_write, unknown_key_hint
from ..robots.types import Robot
from .dlnet import Normaliser, evaluate, init_params
from .grids import dl_train_grid, snap_to_axes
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
    if robot is not None and not trained_for(meta, robot):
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
            k: {n: jax.device_put(v) for n, v in layer.items()}
            for k, layer in params["params"].items()
        }
    }
    return PairModel(params=params, metadata=meta)


TRUST_LEVELS = ("certified", "grid-only")
"""What a first level may be trusted with: `"certified"` (the default: "no risk"
implies free for every configuration within the limits) or `"grid-only"` (also
paper-mode models, whose "no risk" is verified on the grid states only)."""


def trained_for(meta: dict, robot: Robot) -> bool:
    """Whether a model's metadata names `robot`: its fingerprint, or that of the robot
    without its scene (`Robot.scene_base`), whose arm pairs a scene leaves as they are.
    The one robot rule of every model reader."""
    trained = meta.get("robot_fingerprint")
    return trained == robot.fingerprint or (bool(robot.scene_base) and trained == robot.scene_base)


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

    if trust not in TRUST_LEVELS:
        raise ValueError(f"trust must be one of {TRUST_LEVELS}, got {trust!r}")
    meta = model.metadata
    name = f"model for {meta.get('robot')!r} pair {meta.get('pair')}"
    if not trained_for(meta, robot):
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


def pair_logits(model: PairModel, reduced: np.ndarray) -> np.ndarray:
    """(N, 3) reduced coordinates (m, rad, rad) -> (N,) float32 logits of p_free, with
    the model's grid rounding (certified mode) and normalisation."""

    x = model.normaliser(snap_to_grid(model, np.asarray(reduced, np.float64)))
    return evaluate(model.params, x.astype(np.float32), model.hidden)
