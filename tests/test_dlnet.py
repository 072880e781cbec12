"""DLNet (against a NumPy forward pass), training, the threshold K (brute force and
the paper's bisection), the certified margin (against forward kinematics), model
files (round trip, wrong robot or pair, corruption) and the shipped models."""

import json
import pathlib

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.learning import dlnet, grids, model_fit, reduction, threshold
from dlgjk_jax._src.learning import model_file as model

TRAIN = dlnet.TrainConfig(epochs=12, batch_size=256, learning_rate=0.05)


def numpy_forward(params, x):
    """Reference forward pass: ReLU hidden layers, linear output logit."""
    layers = params["params"]
    h = x
    for i in range(len(layers)):
        w, b = np.asarray(layers[f"Dense_{i}"]["kernel"]), np.asarray(layers[f"Dense_{i}"]["bias"])
        h = h @ w + b
        if i < len(layers) - 1:
            h = np.maximum(h, 0)
    return h[..., 0]


def test_paper_topology_and_forward_pass(rng):
    params = dlnet.init_params()
    shapes = [layer["kernel"].shape for layer in params["params"].values()]
    assert shapes == [(3, 12), (12, 24), (24, 6), (6, 1)]  # 3:12:24:6:1, paper Fig. 12
    x = rng.uniform(-1, 1, (300, 3)).astype(np.float32)
    for batch in [(), (1,), (3, 2)]:
        xb = x[: int(np.prod(batch))].reshape(*batch, 3)
        got = jax.jit(dlnet.logit_free)(params, jnp.asarray(xb))
        np.testing.assert_allclose(np.asarray(got), numpy_forward(params, xb), atol=1e-5)
    np.testing.assert_allclose(
        dlnet.evaluate(params, x, chunk=128), numpy_forward(params, x), atol=1e-5
    )
    wide = dlnet.init_params((8, 8))
    assert [v["kernel"].shape for v in wide["params"].values()] == [(3, 8), (8, 8), (8, 1)]


def test_evaluate_pads_batches_to_fixed_sizes(rng, monkeypatch):
    """Any batch length up to 256 compiles once (`batching.padded_chunks`), with the
    same logits as one unpadded call (chex counts the traces)."""
    params = dlnet.init_params()
    counted = chex.assert_max_traces(dlnet.batched_logits.__wrapped__, n=1)
    monkeypatch.setattr(dlnet, "batched_logits", jax.jit(counted, static_argnames=("hidden",)))
    for n in (70, 100, 199, 256):
        x = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        chex.assert_trees_all_close(dlnet.evaluate(params, x), numpy_forward(params, x), atol=1e-5)


def test_training_lowers_bce_and_learns_a_boundary(rng):
    x = rng.uniform(-1, 1, (40_000, 3)).astype(np.float32)
    free = x[:, 0] + 0.5 * np.sin(3 * x[:, 1]) > 0
    params, losses, _, _ = dlnet.train(x, free, TRAIN, progress=False)
    assert losses[-1] < 0.5 * losses[0]
    logits = numpy_forward(params, x)
    p = 1 / (1 + np.exp(-logits))
    bce = -np.mean(free * np.log(p + 1e-12) + (~free) * np.log(1 - p + 1e-12))
    assert bce == pytest.approx(losses[-1], rel=0.5)  # recorded loss is the BCE
    assert np.mean((logits > 0) == free) > 0.95
    again, losses2, _, _ = dlnet.train(x, free, TRAIN, progress=False)
    np.testing.assert_array_equal(losses, losses2)  # fixed seeds: deterministic


def test_threshold_is_the_largest_unsafe_logit(rng):
    logits = rng.normal(size=5000)
    free = logits + rng.normal(scale=0.7, size=5000) > 0
    sel = threshold.select_threshold(logits, free)
    brute = max(v for v, f in zip(logits, free, strict=True) if not f)
    assert sel["logit_k_min"] == brute
    assert threshold.k_is_safe(logits, free, sel["logit_k"])
    assert not threshold.k_is_safe(logits, free, brute - 1e-9)
    assert abs(threshold.bisect_k_min(logits, free) - brute) < 1e-5  # paper Fig. 14
    assert sel["p"] == np.mean(logits <= sel["logit_k"]) and sel["p_unsafe"] == np.mean(~free)
    assert sel["p"] >= sel["p_unsafe"]
    dist = np.abs(logits) + rng.uniform(0, 0.01, 5000)
    curve = threshold.gate_curve(logits, free, dist, ks=[0.3, 0.6, 0.9])
    for k, p, det in zip(curve["k"], curve["p"], curve["detection_distance_m"], strict=True):
        lk = np.log(k / (1 - k))
        assert p == pytest.approx(np.mean(logits <= lk))
        assert det == pytest.approx(dist[logits > lk].min())
    assert curve["p"] == sorted(curve["p"])  # more cautious K, more GJK calls (Fig. 15)


def test_certified_margin_bounds_collider_motion(robot, rng):
    """FK reference: moving a configuration to its nearest grid point moves no
    collider point, relative to the other arm, by more than delta."""
    grid = grids.dl_train_grid(robot, "LF-RF")
    delta = threshold.certified_margin(robot, grid)
    rho = threshold.shoulder_radius(robot, "LF")
    assert 0.2 < rho < 1.5
    assert delta > 0.005 + rho * np.radians(0.5) / 2  # half a lift step and more
    la, sa, lb, sb = reduction.pair_joints(robot, "LF-RF")
    q = rng.uniform(robot.lower, robot.upper, (400, robot.n_joints))
    q[:, la] = rng.uniform(0.0, 0.25, 400)
    q[:, lb] = rng.uniform(0.0, 0.25, 400)
    red = dlgjk_jax.reduced_coordinates(robot, "LF-RF", q)
    steps = np.array([a.step for a in grid.axes])
    lower = np.array([a.lower for a in grid.axes])
    snapped = lower + np.round((red - lower) / steps) * steps
    g = q.copy()
    g[:, la] = q[:, lb] + snapped[:, 0]
    g[:, sa], g[:, sb] = snapped[:, 1], snapped[:, 2]
    fq = np.asarray(dlgjk_jax.forward_kinematics(robot, q))
    fg = np.asarray(dlgjk_jax.forward_kinematics(robot, g))
    worst = np.zeros(400)
    for arm in ("LF", "RF"):
        move = np.zeros(400)
        for c in robot.colliders:
            if c.arm == arm:
                pq = np.einsum("nij,kj->nki", fq[:, c.link, :3, :3], c.points)
                pg = np.einsum("nij,kj->nki", fg[:, c.link, :3, :3], c.points)
                pq += fq[:, c.link, None, :3, 3]
                pg += fg[:, c.link, None, :3, 3]
                move = np.maximum(move, np.linalg.norm(pq - pg, axis=-1).max(-1))
        worst += move
    assert (worst <= delta).all()
    assert worst.max() > 0.3 * delta  # the bound is not vacuous


@pytest.fixture(scope="module")
def coarse_model(coarse, coarse_data):  # noqa: F811
    return model_fit.fit_pair_model(coarse, coarse_data, TRAIN, progress=False)


@pytest.mark.slow
def test_fit_selects_a_safe_threshold(coarse, coarse_data, coarse_model):  # noqa: F811
    meta = coarse_model.metadata
    margin = meta["margin_m"]
    assert margin > 0 and meta["mode"] == "certified"
    free = coarse_data.free(margin).reshape(-1)
    logits = model.pair_logits(coarse_model, coarse_data.grid.reduced(np.arange(free.size)))
    no_risk = logits > coarse_model.logit_k
    assert not (no_risk & ~free).any()
    assert no_risk.any()  # the gate does save work
    th = meta["threshold"]
    assert th["p"] == pytest.approx(1 - no_risk.mean())
    assert th["p_unsafe"] == pytest.approx(np.mean(~free))
    assert abs(meta["k_min_bisection"] - th["k_min"]) < 1e-4
    assert len(meta["loss_curve"]) == TRAIN.epochs


@pytest.mark.slow
def test_verify_checks_off_grid_with_the_exact_checker(coarse, coarse_data, coarse_model):  # noqa: F811
    report = model_fit.verify_model(coarse, coarse_model, coarse_data, samples=3000)
    assert report.ok and report.grid_false_free == 0
    assert report.uniform_false_free == 0 and report.near_contact_false_free == 0
    assert report.near_contact_no_risk > 100  # states judged free near contact were checked
    assert report.near_contact_min_distance_no_risk_m > 0


@pytest.mark.slow
def test_paper_mode_is_selectable(coarse, coarse_data):  # noqa: F811
    paper = model_fit.fit_pair_model(coarse, coarse_data, TRAIN, mode="paper", progress=False)
    assert paper.metadata["margin_m"] == 0 and not paper.rounded
    report = model_fit.verify_model(coarse, paper, coarse_data, samples=500)
    assert report.grid_false_free == 0


def test_model_file_round_trip_and_rejections(robot, coarse, coarse_model, tmp_path):  # noqa: F811
    path = model.save_model(coarse_model, tmp_path / "m.dlnet")
    back = model.load_model(path, coarse, "LF-RF")
    x = np.random.default_rng(0).uniform(-1, 1, (100, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        dlnet.evaluate(back.params, x), dlnet.evaluate(coarse_model.params, x)
    )
    assert back.metadata == json.loads(json.dumps(coarse_model.metadata))
    with pytest.raises(model.ModelError, match="fingerprint"):
        model.load_model(path, robot)
    with pytest.raises(model.ModelError, match="pair LF-RF, not RF-RS"):
        model.load_model(path, coarse, "RF-RS")
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 3] ^= 0x01
    (tmp_path / "bad.dlnet").write_bytes(bytes(raw))
    with pytest.raises(model.ModelError, match="bad.dlnet"):
        model.load_model(tmp_path / "bad.dlnet", coarse)
    (tmp_path / "cut.dlnet").write_bytes(path.read_bytes()[:200])
    with pytest.raises(model.ModelError, match="cut.dlnet"):
        model.load_model(tmp_path / "cut.dlnet", coarse)


@pytest.mark.slow
@pytest.mark.parametrize("pair", ["LF-RF", "RF-RS", "LF-LS"])
def test_shipped_models_verified_on_a_sample(robot, pair):
    """Reduced `dlgjk verify`: grid states and off-grid configurations, checked by
    the exact checker, are never judged "no risk" while not free."""
    path = model.model_path(robot, pair)
    m = model.load_model(path, robot, pair)
    assert m.rounded and m.metadata["margin_m"] > 0
    rng = np.random.default_rng(sum(map(ord, pair)))
    grid = grids.dl_train_grid(robot, pair)
    flat = rng.integers(0, grid.size, 4096)
    q_grid = grid.configurations(robot, flat)
    q_off = rng.uniform(robot.lower, robot.upper, (4096, robot.n_joints)).astype(np.float32)
    for q, margin in ((q_grid, m.metadata["margin_m"]), (q_off, 0.0)):
        judged = model.pair_logits(m, dlgjk_jax.reduced_coordinates(robot, pair, q)) > m.logit_k
        res = dlgjk_jax.exact_check(robot, q, pairs=[pair.split("-")])
        assert not (judged & (res.collision | (res.distance <= margin))).any()
        assert judged.mean() > 0.3  # it does skip GJK
    assert pathlib.Path(path).stat().st_size < 100_000


def test_verify_holds_k_to_the_rounding_bound_by_the_labels(coarse, coarse_data, coarse_model):  # noqa: F811
    """verify's rounding check uses the dataset's labels, not the stored K_min: with K
    moved to K_min (no slack), some unsafe state's float64 logit plus its proven rounding
    bound exceeds K, and verification fails; the model as fitted passes."""
    from dlgjk_jax._src.learning.model_fit import _worst_unsafe_logit

    th = coarse_model.metadata["threshold"]
    free = coarse_data.free(coarse_model.metadata["margin_m"]).reshape(-1)
    reduced = coarse_data.grid.reduced(np.arange(free.size))
    worst = _worst_unsafe_logit(coarse_model, reduced[~free])
    assert th["logit_k_min"] < worst <= th["logit_k"]  # the bound is real, and covered
    bare = model.PairModel(
        coarse_model.params,
        {**coarse_model.metadata, "threshold": {**th, "logit_k": th["logit_k_min"]}},
    )
    report = model_fit.verify_model(coarse, bare, coarse_data, samples=200)
    assert not report.rounding_slack_ok and not report.ok
