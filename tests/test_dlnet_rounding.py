"""DLNet's float32 rounding: the proven bound on how far any evaluation order can move a
logit, the native kernel that uses another order, and the thresholds that cover it.

The judge of the bound is the network in float64 at the exact inputs (within 1e-12 of
exact arithmetic, far below the float32 differences being bounded); the evaluations
under test are float32 in several summation orders, with inputs computed by the
float32 grid rule, as the guard and the jitted first level compute them.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dlgjk_jax._src.geometry import native_library
from dlgjk_jax._src.learning import threshold
from dlgjk_jax._src.learning.dlnet import batched_logits, dense_layers, init_params, logit_free
from dlgjk_jax._src.learning.grids import snap_to_axes
from dlgjk_jax._src.learning.model_file import (
    ModelError,
    PairModel,
    grid_axes,
    load_model,
    model_path,
    save_model,
)
from dlgjk_jax._src.learning.model_fit import model_rounding_slack
from dlgjk_jax._src.robots.io import load_robot

needs_native = pytest.mark.skipif(
    not native_library.native_available(), reason=str(native_library.native_unavailable_reason())
)
ROBOT = load_robot("four_arm")


def shipped(pair=("LF", "RF")) -> PairModel:
    return load_model(model_path(ROBOT, pair), ROBOT, pair)


def float64_logits(layers, x):
    a = np.asarray(x, np.float64)
    for i, (w, b) in enumerate(layers):
        a = a @ np.asarray(w, np.float64) + np.asarray(b, np.float64)
        a = np.maximum(a, 0) if i < len(layers) - 1 else a
    return a[:, 0]


def float32_orders(layers, x32):
    """The network in float32, three summation orders: NumPy's BLAS, terms in order,
    terms in reverse order (each product and sum rounded to float32)."""
    out = {}
    a = x32
    for i, (w, b) in enumerate(layers):
        a = a @ w + b
        a = np.maximum(a, np.float32(0)) if i < len(layers) - 1 else a
    out["blas"] = a[:, 0]
    for name, order in (("forward", 1), ("reverse", -1)):
        a = x32
        for i, (w, b) in enumerate(layers):
            z = np.broadcast_to(b, (len(a), len(b))).astype(np.float32)
            for k in range(w.shape[0])[::order]:
                z = (z + a[:, k : k + 1] * w[k]).astype(np.float32)
            a = np.maximum(z, np.float32(0)) if i < len(layers) - 1 else z
        out[name] = a[:, 0]
    return out


def grid_states(model, n, seed=0):
    """(x* float64 exact normalised inputs, x float32 by the float32 grid rule) of n
    random grid states, a quarter of them at the grid's corners and edges."""
    lower, step, top = grid_axes(model)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, top + 1, (n, 3)).astype(np.float64)
    idx[: n // 4] = rng.choice([0.0, 1.0], (n // 4, 3)) * top
    exact = lower + idx * step
    center = np.asarray(model.normaliser.center)
    half = np.asarray(model.normaliser.half_range)
    f32 = snap_to_axes(
        exact.astype(np.float32), *(np.float32(v) for v in (lower, step)), np.float32(top)
    )
    x32 = ((f32 - center.astype(np.float32)) / half.astype(np.float32)).astype(np.float32)
    return (exact - center) / half, x32


@pytest.mark.parametrize("pair", [("LF", "RF"), ("RF", "RS"), ("LF", "LS")])
def test_the_error_bound_covers_every_float32_order_of_the_shipped_networks(pair):
    model = shipped(pair)
    layers = dense_layers(model.params)
    x_exact, x32 = grid_states(model, 20_000)
    lower, step, top = grid_axes(model)
    err = threshold.grid_input_error(
        lower, step, top, model.normaliser.center, model.normaliser.half_range
    )
    assert np.all(np.abs(x32 - x_exact) <= err)  # the input part of the bound
    bound, logits64 = threshold.logit_error_bound(layers, x_exact, err)
    assert np.abs(logits64 - float64_logits(layers, x_exact)).max() < 1e-9
    results = float32_orders(layers, x32)
    results["jax"] = np.asarray(batched_logits(model.params, jnp.asarray(x32), model.hidden, "jax"))
    if native_library.native_available():
        results["native"] = np.asarray(
            batched_logits(model.params, jnp.asarray(x32), model.hidden, "native")
        )
    spread = 0.0
    for name, value in results.items():
        gap = np.abs(value.astype(np.float64) - logits64)
        assert np.all(gap <= bound), (name, float((gap - bound).max()))
        spread = max(spread, float(np.abs(value - results["blas"]).max()))
    assert spread > 0  # the orders do differ: the bound is doing work
    assert bound.max() < 0.5  # and it is not vacuous on these networks


def test_the_error_bound_covers_random_networks_of_the_sampled_topology():
    """Wider layers (16:64:64:16:1, the sampled models' shape) and random weights."""
    params = init_params((64, 64, 16), seed=3, n_inputs=16)
    layers = dense_layers(params)
    rng = np.random.default_rng(1)
    x_exact = rng.uniform(-1, 1, (5_000, 16))
    x32 = x_exact.astype(np.float32)
    bound, logits64 = threshold.logit_error_bound(
        layers, x_exact, np.full(16, threshold.UNIT_ROUNDOFF_F32)
    )
    for name, value in float32_orders(layers, x32).items():
        assert np.all(np.abs(value.astype(np.float64) - logits64) <= bound), name


@needs_native
@pytest.mark.sanitize
def test_native_logits_agree_with_flax_within_the_bound_and_keep_nan():
    model = shipped()
    layers = dense_layers(model.params)
    x_exact, x32 = grid_states(model, 4_099, seed=2)  # not a multiple of any block
    bound, logits64 = threshold.logit_error_bound(layers, x_exact, np.zeros(3) + 1e-6)
    native = np.asarray(batched_logits(model.params, jnp.asarray(x32), model.hidden, "native"))
    assert np.all(np.abs(native - logits64) <= bound)
    with_nan = x32.copy()
    with_nan[[0, 17, 4_098], 1] = np.nan
    out = np.asarray(batched_logits(model.params, jnp.asarray(with_nan), model.hidden, "native"))
    assert np.isnan(out[[0, 17, 4_098]]).all()  # NaN is "at risk", never a finite logit
    assert np.isfinite(np.delete(out, [0, 17, 4_098])).all()
    # jit and vmap of one state, and a batch of inputs of any leading shape
    one = jax.jit(jax.vmap(lambda v: logit_free(model.params, v, model.hidden, "native")))
    assert np.array_equal(np.asarray(one(jnp.asarray(x32[:40]))), native[:40])
    cube = logit_free(
        model.params, jnp.asarray(x32[:24]).reshape(2, 4, 3, 3), model.hidden, "native"
    )
    assert np.array_equal(np.asarray(cube).reshape(-1), native[:24])


@needs_native
def test_the_avx_and_sse_kernels_agree_bit_for_bit(monkeypatch):
    """The kernel reads DLGJK_SIMD at each call: the same compiled call, both widths."""
    params = init_params((12, 24, 6), seed=5)
    x = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (3001, 3)).astype(np.float32))
    call = jax.jit(lambda v: batched_logits(params, v, (12, 24, 6), "native"))
    outs = []
    for simd in ("sse", "auto"):
        monkeypatch.setenv("DLGJK_SIMD", simd)
        outs.append(np.asarray(call(x)))
    assert np.array_equal(outs[0], outs[1])


@needs_native
@pytest.mark.sanitize
def test_the_native_kernel_refuses_malformed_operands():
    target = native_library.DLNET_LOGITS_TARGETS[np.dtype(np.float32)][0]
    out = jax.ShapeDtypeStruct((5,), jnp.float32)
    call = jax.ffi.ffi_call(target, out)
    x = jnp.zeros((5, 3), jnp.float32)
    good = 3 * 2 + 2 + 2 * 1 + 1
    cases = {
        "params has 10 values": (x, jnp.zeros((1, 10)), [3, 2, 1]),
        "widths[0]": (x, jnp.zeros((1, good)), [4, 2, 1]),
        "last width": (x, jnp.zeros((1, good)), [3, 2, 2]),
        "outside [1, 256]": (x, jnp.zeros((1, 3 * 300 + 300 + 301)), [3, 300, 1]),
        "at least two": (x, jnp.zeros((1, good)), [3]),
        "rank": (jnp.zeros((5,), jnp.float32), jnp.zeros((1, good)), [3, 2, 1]),
    }
    for message, (xs, params, widths) in cases.items():
        with pytest.raises(Exception, match=message.replace("[", r"\[").replace("]", r"\]")):
            call(
                xs, params.astype(jnp.float32), jnp.asarray([widths], jnp.int32)
            ).block_until_ready()
    ok = call(x, jnp.zeros((1, good), jnp.float32), jnp.asarray([[3, 2, 1]], jnp.int32))
    assert np.array_equal(np.asarray(ok), np.zeros(5))


def _resaved(tmp_path, model, **threshold_changes):
    th = {
        k: v
        for k, v in {**model.metadata["threshold"], **threshold_changes}.items()
        if v is not None
    }
    path = tmp_path / "m.dlnet"
    save_model(PairModel(model.params, {**model.metadata, "threshold": th}), path)
    return path


def test_a_model_whose_k_is_below_its_rounding_slack_is_refused(tmp_path):
    model = shipped()
    th = model.metadata["threshold"]
    half = th["logit_k_min"] + th["rounding_slack"] / 2
    with pytest.raises(ModelError, match=r"metadata\.threshold\.logit_k: .* rounding_slack"):
        load_model(_resaved(tmp_path, model, logit_k=half), ROBOT)
    with pytest.raises(ModelError, match=r"metadata\.threshold\.rounding_slack: missing"):
        load_model(_resaved(tmp_path, model, rounding_slack=None), ROBOT)
    with pytest.raises(ModelError, match=r"rounding_slack: missing or not a number >= 0"):
        load_model(_resaved(tmp_path, model, rounding_slack=-0.1), ROBOT)


def test_a_tampered_normaliser_or_grid_is_refused(tmp_path):
    """The rounding bound assumes every grid input in [-1, 1]: a normaliser that is not
    the grid's, or a grid axis that is not finite, is refused on load (a false "free"
    through an infinite input would otherwise be possible)."""
    model = shipped()
    meta = model.metadata
    norm = meta["normaliser"]
    axes = meta["grid"]["axes"]
    bad_axes = [dict(axes[0], step=0.0), *axes[1:]]
    cases = {
        "does not map": {"normaliser": {**norm, "center": [0.1, *norm["center"][1:]]}},
        "finite centres": {"normaliser": {**norm, "center": [float("inf"), 0.0, 0.0]}},
        r"axes\[0\]: needs finite": {"grid": {**meta["grid"], "axes": bad_axes}},
    }
    for message, change in cases.items():
        path = tmp_path / "m.dlnet"
        save_model(PairModel(model.params, {**meta, **change}), path)
        with pytest.raises(ModelError, match=message):
            load_model(path, ROBOT)


@pytest.mark.parametrize("pair", [("LF", "RF"), ("RF", "RS"), ("LF", "LS")])
def test_each_shipped_k_covers_the_rounding_slack_over_a_sample_of_its_grid(pair):
    """The slack over 300,000 random grid states is a lower bound of the slack over the
    whole grid (`tools/relabel_models.py` computed that): the stored one must reach
    it, and K must sit it above K_min."""
    model = shipped(pair)
    th = model.metadata["threshold"]
    lower, step, top = grid_axes(model)
    idx = np.random.default_rng(7).integers(0, top + 1, (300_000, 3))
    norm = model.normaliser
    x = (lower + idx * step - np.asarray(norm.center)) / np.asarray(norm.half_range)
    error = threshold.grid_input_error(lower, step, top, norm.center, norm.half_range)
    bound, logits = threshold.logit_error_bound(dense_layers(model.params), x, error)
    near = logits <= th["logit_k_min"] + bound
    sampled = 2 * float(bound[near].max())
    assert near.any() and 0 < sampled <= th["rounding_slack"]
    assert th["logit_k"] >= th["logit_k_min"] + th["rounding_slack"]


@pytest.mark.slow
def test_model_rounding_slack_recomputes_the_stored_one_over_the_whole_grid():
    """The whole-grid recomputation, as `tools/relabel_models.py` does it, on one
    pair (13 s alone)."""
    model = shipped(("LF", "RF"))
    assert model_rounding_slack(model) == pytest.approx(
        model.metadata["threshold"]["rounding_slack"], rel=1e-12
    )
