"""Re-select the threshold of grid model files with the proven float32 rounding slack.

A grid model's K sits `threshold.rounding_slack` above its K_min (see the module
docstring of `dlgjk_jax.learning.threshold`). Model files written before that rule
hold K = K_min + 1e-3 instead, which `load_model` refuses. This script keeps each
file's network and K_min (the largest unsafe logit, from training), recomputes the
slack from the weights over the model's grid, sets K = K_min + slack and recomputes
P over the grid, then rewrites the file. The labels are not needed: the slack is
taken over every grid state whose logit could reach K_min.

    python tools/rethreshold_models.py                # the shipped four_arm models
    python tools/rethreshold_models.py FILE.dlnet ...
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import flax.serialization
import jax
import numpy as np

from dlgjk_jax.learning.dlnet import init_params
from dlgjk_jax.learning.model_file import (
    MODELS_DIR,
    PairModel,
    _rounding_slack,
    grid_axes,
    save_model,
)
from dlgjk_jax.learning.threshold import _sigmoid


def _read(path: pathlib.Path) -> PairModel:
    """The file's network and metadata, without the threshold check of `load_model`."""
    doc = flax.serialization.msgpack_restore(path.read_bytes())
    meta = json.loads(doc["metadata"])
    template = jax.eval_shape(lambda: init_params(tuple(meta["hidden"])))
    return PairModel(flax.serialization.from_bytes(template, doc["params"]), meta)


def _grid_p(model: PairModel, logit_k: float) -> float:
    """P, the fraction of grid states at or below K, with training's evaluation."""
    from dlgjk_jax.learning.dlnet import evaluate

    lower, step, top = grid_axes(model)
    shape = tuple(int(t) + 1 for t in top)
    below, total = 0, int(np.prod(shape))
    for start in range(0, total, 1 << 20):
        idx = np.stack(np.unravel_index(np.arange(start, min(start + (1 << 20), total)), shape), -1)
        x = model.normaliser(lower + idx * step).astype(np.float32)
        below += int(np.sum(evaluate(model.params, x, model.hidden, backend="jax") <= logit_k))
    return below / total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="*", type=pathlib.Path)
    args = parser.parse_args(argv)
    for path in args.models or sorted(MODELS_DIR.glob("*.dlnet")):
        model = _read(path)
        threshold = dict(model.metadata["threshold"])
        slack = _rounding_slack(
            model.params, model.metadata["grid"], model.normaliser, threshold["logit_k_min"]
        )
        old_k, old_p = threshold["logit_k"], threshold["p"]
        threshold["logit_k"] = threshold["logit_k_min"] + slack
        threshold["k"] = float(_sigmoid(threshold["logit_k"]))
        threshold["rounding_slack"] = slack
        threshold["p"] = _grid_p(model, threshold["logit_k"])
        save_model(PairModel(model.params, {**model.metadata, "threshold": threshold}), path)
        print(
            f"{path.name}: rounding slack {slack:.4f}; logit K {old_k:.4f} -> "
            f"{threshold['logit_k']:.4f}; P {old_p:.4%} -> {threshold['p']:.4%}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
