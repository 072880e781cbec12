"""Re-label and re-threshold grid model files at this code's certified margin.

A certified model's "no risk" rests on its labels: a grid state is free only with
more than the certified margin of clearance (`threshold.certified_margin`), and K sits
the proven rounding slack above the largest logit of an unsafe state. When the
margin grows (the float32 coordinate rounding bound, `threshold.
coordinate_rounding_bound`), `load_model` refuses files labelled with the smaller one.
This script keeps each file's network, relabels the model's DL-Train dataset at the
margin computed now, and selects K_min, K, P and the P/K curve again
(`model_fit.threshold_metadata`, the rule training uses). The files then record the
digests of the dataset they were thresholded on.

    dlgjk dataset --pair all --out datasets
    python tools/relabel_models.py --data datasets              # the shipped four_arm models
    python tools/relabel_models.py --data datasets FILE.dlnet ...
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import flax.serialization
import jax

from dlgjk_jax._src.learning.dataset import dataset_path, load_dataset
from dlgjk_jax._src.learning.dlnet import init_params
from dlgjk_jax._src.learning.model_file import (
    MODELS_DIR,
    PairModel,
    load_model,
    save_model,
)
from dlgjk_jax._src.learning.model_fit import threshold_metadata
from dlgjk_jax._src.robots.io import load_robot


def _read(path: pathlib.Path) -> PairModel:
    """The file's network and metadata, without `load_model`'s margin check."""
    doc = flax.serialization.msgpack_restore(path.read_bytes())
    meta = json.loads(doc["metadata"])
    template = jax.eval_shape(lambda: init_params(tuple(meta["hidden"])))
    return PairModel(flax.serialization.from_bytes(template, doc["params"]), meta)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="*", type=pathlib.Path)
    parser.add_argument("--data", type=pathlib.Path, required=True, help="folder of the datasets")
    args = parser.parse_args(argv)
    for path in args.models or sorted(MODELS_DIR.glob("*.dlnet")):
        model = _read(path)
        meta = model.metadata
        robot = load_robot(meta["robot"])
        dataset = load_dataset(dataset_path(args.data, robot, meta["pair"]), robot)
        old = meta["threshold"]
        new = threshold_metadata(robot, dataset, model.params, meta["hidden"], meta["mode"])
        save_model(PairModel(model.params, {**meta, **new}), path)
        load_model(path, robot)  # the file as users load it
        t = new["threshold"]
        print(
            f"{path.name}: margin {meta['margin_m'] * 1e3:.6f} -> {new['margin_m'] * 1e3:.6f} mm; "
            f"logit K_min {old['logit_k_min']:.4f} -> {t['logit_k_min']:.4f}, K "
            f"{old['logit_k']:.4f} -> {t['logit_k']:.4f}; P {old['p']:.4%} -> {t['p']:.4%}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
