"""DLNet: the paper's first-level network, in Flax, trained with optax SGD and BCE.

Section 4.2.2: a fully connected 3:12:24:6:1 network with ReLU hidden layers and a
sigmoid output (the paper's OutDL, here `p_free`, the probability that the state
is free) over the reduced coordinates `[Hvalue, shoulder_a, shoulder_b]`, trained
on the DL-Train set with stochastic gradient descent and binary cross-entropy.

The network is a pure function of its parameters (`logit_free(params, x)`, one
state; `jax.vmap` batches it). Inputs are normalised to [-1, 1] by the grid's
range, stored with the model. Training draws shuffled minibatches from the whole
DL-Train set with a fixed seed and records the mean loss per epoch (Fig. 13).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..batching import padded_chunks
from ..geometry.native_library import DLNET_LOGITS_TARGETS, check_backend, dispatch
from .threshold import select_threshold

PAPER_HIDDEN = (12, 24, 6)
"""Hidden layer sizes of the paper's DLNet (Fig. 12)."""


class DLNet(nn.Module):
    """Fully connected ReLU network with one logit output (sigmoid gives `p_free`).

    Its dots run at float32 precision on every platform (`Precision.HIGHEST`, no
    TF32 or bfloat16 passes on GPU), which `threshold`'s rounding bound assumes."""

    hidden: Sequence[int] = PAPER_HIDDEN

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        """x: (..., n_in) normalised inputs (the paper's 3 reduced coordinates, or a
        sampled pair's joint values). Returns (...) logits of p_free."""
        highest = jax.lax.Precision.HIGHEST
        for width in self.hidden:
            x = nn.relu(nn.Dense(width, precision=highest)(x))
        return nn.Dense(1, precision=highest)(x)[..., 0]


@dataclasses.dataclass(frozen=True)
class Normaliser:
    """Affine map of reduced coordinates (m, rad, rad) onto [-1, 1]^3."""

    center: tuple[float, float, float]
    half_range: tuple[float, float, float]

    @classmethod
    def from_grid(cls, grid) -> "Normaliser":
        lo = np.array([a.lower for a in grid.axes])
        hi = np.array([a.values(a.count - 1) for a in grid.axes])
        return cls(
            tuple(map(float, (lo + hi) / 2)), tuple(map(float, np.maximum((hi - lo) / 2, 1e-12)))
        )

    def __call__(self, reduced):
        """(..., 3) reduced coordinates -> (..., 3) normalised inputs (same array type)."""
        xp = jnp if isinstance(reduced, jax.Array) else np
        center = xp.asarray(self.center, reduced.dtype)
        half = xp.asarray(self.half_range, reduced.dtype)
        return (reduced - center) / half


def init_params(hidden: Sequence[int] = PAPER_HIDDEN, seed: int = 0, n_inputs: int = 3):
    """Initial parameters (Flax default initialisers, fixed seed) for n_inputs inputs."""
    x = jnp.zeros((1, n_inputs), jnp.float32)
    return DLNet(tuple(hidden)).init(jax.random.PRNGKey(seed), x)


def logit_free(
    params, x: jax.Array, hidden: Sequence[int] = PAPER_HIDDEN, backend: str | None = "jax"
) -> jax.Array:
    """Logit of `p_free` for normalised inputs x: (..., n_in) float32 -> (...).

    `backend`: "jax" (default: Flax, differentiable, every platform), "native" (the
    XLA FFI custom call `native/dlnet_logits.cc`, CPU only, not differentiable: the
    same network summed in another order, equal to float32 rounding, a difference
    that `threshold.rounding_slack` bounds and every grid model's K covers), or None
    (native on CPU where built, else JAX). Works under `jit` and `vmap`.
    """
    hidden = tuple(hidden)
    check_backend(backend)

    def reference(v):
        return DLNet(hidden).apply(params, v)

    def native(v):
        flat = flat_parameters(params)
        widths = jnp.asarray([v.shape[-1], *hidden, 1], jnp.int32)
        rows = v.reshape(-1, v.shape[-1]).astype(jnp.float32)
        out = jax.ShapeDtypeStruct(rows.shape[:1], jnp.float32)
        call = jax.ffi.ffi_call(
            DLNET_LOGITS_TARGETS[np.dtype(np.float32)][0], out, vmap_method="expand_dims"
        )
        logits = call(rows, flat[None], widths[None])
        return logits.reshape(v.shape[:-1])

    return dispatch(backend, native, reference, x)


@functools.partial(jax.jit, static_argnames=("hidden", "backend"))
def batched_logits(
    params, x: jax.Array, hidden: tuple[int, ...] = PAPER_HIDDEN, backend: str | None = None
) -> jax.Array:
    """(N, n_in) normalised inputs -> (N,) float32 logits (one state per row);
    `backend` as `logit_free`'s, the native kernel on CPU by default."""
    return jax.vmap(lambda row: logit_free(params, row, hidden, backend))(x)


def _dense(params) -> list:
    """[(kernel, bias), ...] of a DLNet's parameters, input to output, as stored (JAX
    or NumPy, traceable): the one place that knows Flax's `Dense_i` names."""
    layers = params["params"]
    return [
        (layers[f"Dense_{i}"]["kernel"], layers[f"Dense_{i}"]["bias"]) for i in range(len(layers))
    ]


def dense_layers(params) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(kernel (n_in, n_out), bias (n_out,)), ...] of a DLNet's parameters, input to
    output, as NumPy arrays (for NumPy twins)."""
    return [(np.asarray(k), np.asarray(b)) for k, b in _dense(params)]


def flat_parameters(params) -> jax.Array:
    """(P,) float32: per layer the kernel (row-major) then the bias, input to output,
    the layout of the native kernels (`native/dlnet_math.h`). Traceable."""
    return jnp.concatenate([jnp.ravel(t) for k, b in _dense(params) for t in (k, b)]).astype(
        jnp.float32
    )


def evaluate(
    params,
    x: np.ndarray,
    hidden: Sequence[int] = PAPER_HIDDEN,
    chunk: int = 1 << 20,
    backend: str | None = None,
):
    """(N, n_in) normalised inputs -> (N,) float32 logits, in chunks padded by
    `batching.padded_chunks` (a fixed set of compilations, none in steady state);
    `backend` as `logit_free`'s."""
    hidden = tuple(hidden)
    out = np.empty(len(x), np.float32)
    for start, stop, size in padded_chunks(len(x), chunk):
        part = x[start:stop]
        if len(part) < size:
            part = np.concatenate([part, np.zeros((size - len(part), x.shape[1]), part.dtype)])
        logits = batched_logits(params, jax.device_put(part), hidden, backend)
        out[start:stop] = np.asarray(logits)[: stop - start]
    return out


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Training settings (SGD with momentum, BCE on logits)."""

    hidden: tuple[int, ...] = PAPER_HIDDEN
    epochs: int = 30
    batch_size: int = 1024
    learning_rate: float = 0.05
    momentum: float = 0.9
    unsafe_weight: float = 1.0
    """Loss weight of the not-free states (free states weigh 1)."""
    hard_rounds: int = 0
    """Rounds of hard-example fine-tuning after `epochs`: the not-free states the
    network calls free (logit > 0) get weight `hard_weight`, then `hard_epochs` more
    epochs. K_min is set by the worst such state, so this targets it directly."""
    hard_weight: float = 30.0
    hard_epochs: int = 3
    seed: int = 0


def _train_epoch_fn(cfg: TrainConfig):
    tx = optax.sgd(cfg.learning_rate, momentum=cfg.momentum)

    def loss_fn(params, x, y, w):
        logits = logit_free(params, x, cfg.hidden)
        return jnp.sum(w * optax.sigmoid_binary_cross_entropy(logits, y)) / jnp.sum(w)

    @jax.jit
    def run(params, opt_state, xs, ys, ws):
        """scan over minibatches: xs (steps, B, n_in), ys, ws (steps, B)."""

        def step(carry, batch):
            params, opt_state = carry
            loss, grads = jax.value_and_grad(loss_fn)(params, *batch)
            updates, opt_state = tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), loss

        (params, opt_state), losses = jax.lax.scan(step, (params, opt_state), (xs, ys, ws))
        return params, opt_state, jnp.mean(losses)

    return tx, run


def train(
    x: np.ndarray,
    free: np.ndarray,
    cfg: TrainConfig = TrainConfig(),
    *,
    progress: bool = True,
):
    """Fit DLNet to labelled states.

    Args:
      x: (N, n_in) float32 normalised inputs (reduced coordinates or joint values).
      free: (N,) bool target (True: free, p_free -> 1).
      cfg: training settings.
      progress: show a tqdm bar over epochs with the loss.

    Returns:
      (params, losses, seconds, rounds): trained parameters, mean (weighted) BCE per
      epoch, wall time, and K_min / P before and after each hard-example round.
    """
    from tqdm.auto import tqdm

    x = np.asarray(x, np.float32)
    y = np.asarray(free, np.float32)
    w = np.where(free, 1.0, cfg.unsafe_weight).astype(np.float32)
    rng = np.random.default_rng(cfg.seed)
    params = init_params(cfg.hidden, cfg.seed, x.shape[1])
    steps_per_call = 512
    block = steps_per_call * cfg.batch_size
    tx, run = _train_epoch_fn(cfg)
    opt_state = tx.init(params)
    losses = []
    rounds = []
    start = time.perf_counter()

    def epochs(n, weights, label):
        nonlocal params, opt_state
        bar = tqdm(range(n), desc=label, disable=not progress, unit="epoch")
        for _ in bar:
            order = rng.permutation(len(x))
            n_blocks = max(1, len(x) // block)  # drop the ragged tail of each shuffled epoch
            epoch_loss = []
            for b in range(n_blocks):
                idx = order[b * block : (b + 1) * block]
                if len(idx) < block:  # tiny datasets: sample with replacement to fill a block
                    idx = rng.choice(order, block)
                shape = (steps_per_call, cfg.batch_size)
                params, opt_state, loss = run(
                    params,
                    opt_state,
                    jnp.asarray(x[idx].reshape(*shape, x.shape[1])),
                    jnp.asarray(y[idx].reshape(shape)),
                    jnp.asarray(weights[idx].reshape(shape)),
                )
                epoch_loss.append(float(loss))
            losses.append(float(np.mean(epoch_loss)))
            bar.set_postfix(loss=f"{losses[-1]:.4f}")

    def record(r):

        sel = select_threshold(evaluate(params, x, cfg.hidden), free)
        rounds.append({"round": r, "logit_k_min": sel["logit_k_min"], "p": sel["p"]})
        return sel

    epochs(cfg.epochs, w, "DLNet epochs")
    for r in range(cfg.hard_rounds):
        record(r)
        logits = evaluate(params, x, cfg.hidden)
        hard = ~free & (logits > 0)
        w_round = np.where(hard, cfg.hard_weight, w).astype(np.float32)
        epochs(cfg.hard_epochs, w_round, f"hard round {r + 1}")
    if cfg.hard_rounds:
        record(cfg.hard_rounds)
    return params, np.array(losses), time.perf_counter() - start, rounds
