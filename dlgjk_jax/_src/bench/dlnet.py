"""`dlgjk bench dlnet`: DLNet over a whole DL-Train grid, native and pure JAX side by side,
with the shipped models' figures."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np

from ..geometry.native_library import native_available
from ..learning.dlnet import evaluate
from ..learning.grids import dl_train_grid
from ..learning.model_file import load_model, model_path, snap_to_grid
from ..robots.types import Robot
from .result import BenchResult
from .timing import best_of

INPUT_CHUNK = 1 << 20
"""Grid states whose DLNet inputs `grid_inference` builds at a time."""


def grid_inputs(model, grid) -> np.ndarray:
    """(grid.size, 3) float32 DLNet inputs (snapped, normalised) of a pair's grid."""

    x = np.empty((grid.size, 3), np.float32)
    for start in range(0, grid.size, INPUT_CHUNK):  # small temporaries (fast to allocate)
        flat = np.arange(start, min(start + INPUT_CHUNK, grid.size))
        x[flat] = model.normaliser(snap_to_grid(model, grid.reduced(flat)))
    return x


def grid_inference(model, x: np.ndarray, backend: str | None = None) -> tuple[float, np.ndarray]:
    """(best of 2 seconds, (N,) logits) of DLNet over the inputs x, batched with the
    `backend` kernel ("native", "jax", or None: the native one where built), after a
    warm-up call."""

    out = []

    def run():
        out.clear()  # the previous logits freed first: the same memory as a fresh run
        out.append(evaluate(model.params, x, model.hidden, backend=backend))
        return out[0]

    evaluate(model.params, x[: 1 << 20], model.hidden, backend=backend)  # compile
    return best_of(run, 2), np.asarray(out[0])  # the logits of the last timed run


@dataclasses.dataclass(frozen=True)
class DlnetResult(BenchResult):
    """`bench_dlnet`'s figures: per arm pair the whole grid's inference time (native and pure
    JAX), the logit differences, P recomputed and the model file's."""

    robot: str
    device: str
    backend: str
    pairs: dict[str, Any]

    def text(self) -> str:
        return _text(self.to_json())


def bench_dlnet(robot: Robot, pairs: Sequence[tuple[str, str]] | None = None) -> DlnetResult:
    """Inference time of each shipped DLNet (of the arm `pairs`, default the robot's
    pairs) over its pair's whole DL-Train grid
    (13.2 million states for `four_arm`), batched on the CPU, after a warm-up call,
    with the kernel in use (`seconds`, the native one where built) and the pure-JAX
    one (`seconds_jax`) side by side; the inputs (grid coordinates, snapped and
    normalised) are built before timing. P, the GJK-call rate at the model's K, is
    recomputed from the first kernel's logits (`p`) beside the figure the model file
    holds (`p_model_file`); `max_logit_difference` is the largest difference between
    the two kernels' logits, and `rounding_slack` the proven bound K covers."""

    backend = "native" if native_available() else "jax"
    out: dict[str, Any] = {"robot": robot.name, "device": str(jax.devices()[0])}
    out["backend"], out["pairs"] = backend, {}
    for pair in robot.pairs if pairs is None else pairs:
        model = load_model(model_path(robot, pair), robot, pair)
        grid = dl_train_grid(robot, pair)
        x = grid_inputs(model, grid)
        seconds, logits = grid_inference(model, x, backend)
        seconds_jax, logits_jax = grid_inference(model, x, "jax")
        del x
        out["pairs"]["-".join(pair)] = {
            "states": grid.size,
            "seconds": seconds,
            "seconds_jax": seconds_jax,
            "speedup": seconds_jax / seconds,
            "max_logit_difference": float(np.abs(logits - logits_jax).max()),
            "rounding_slack": model.metadata["threshold"]["rounding_slack"],
            "us_per_state": seconds / grid.size * 1e6,
            "k_min": model.metadata["threshold"]["k_min"],
            "p": float(np.mean(logits <= model.logit_k)),  # recomputed over the grid
            "p_model_file": model.metadata["threshold"]["p"],
            "p_unsafe": model.metadata["threshold"]["p_unsafe"],
            "margin_m": model.metadata["margin_m"],
            "training_s": model.metadata["training"]["seconds"],
        }
    return DlnetResult.from_figures(out)


def _text(res: dict) -> str:
    lines = [
        f"dlgjk bench dlnet -- robot {res['robot']}, {res['device']}; shipped models, "
        f"inference over the whole DL-Train grid, {res['backend']} kernel and pure JAX",
        f"  {'pair':<6} {'states':>11} {'inference':>10} {'per state':>10} {'pure JAX':>9} "
        f"{'K_min':>9} {'P':>7} {'P_unsafe':>8} {'margin':>8} {'training':>9}",
    ]
    for pair, r in res["pairs"].items():
        lines.append(
            f"  {pair:<6} {r['states']:>11,} {r['seconds']:>8.2f} s "
            f"{r['us_per_state'] * 1000:>7.1f} ns {r['seconds_jax']:>7.2f} s "
            f"{r['k_min']:>9.6f} {r['p']:>7.2%} {r['p_unsafe']:>8.2%} "
            f"{r['margin_m'] * 1000:>5.2f} mm {r['training_s'] / 60:>6.1f} min"
        )
    for pair, r in res["pairs"].items():
        lines.append(
            f"  {pair}: kernels differ by at most {r['max_logit_difference']:.1e} in logit; "
            f"K sits {r['rounding_slack']:.3f} above K_min, the proven bound for any order"
        )
    lines.append("  (bound: whole grid < 0.5 s)")
    return "\n".join(lines)
