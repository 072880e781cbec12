"""Every `dlgjk` command that the other test files do not run: the benchmarks (their
figures checked against coal and against the shipped models' own metadata) and the
one-line errors. `demo` and `check` are run in test_cascade.py and test_false_free.py,
`dataset` in test_dataset.py, `train` and `verify` in test_dlnet.py and
test_sampled.py, `figure` in test_false_free.py, `bench urdf` in test_robots.py."""

import contextlib
import io
import json

import pytest

from dlgjk_jax import cli
from dlgjk_jax.model import load_model, model_path


def run_json(args):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = cli.main([*args, "--json"])
    return rc, json.loads(out.getvalue())


def test_bench_gjk_agrees_with_coal():
    rc, res = run_json(["bench", "gjk", "--queries", "3000", "--states", "2048"])
    assert rc == 0 and res["gjk_queries"] == 3000 and res["coal_queries"] == 3000
    assert res["max_diff_over_gjk_tolerance"] <= 1.0  # within GJK's relative gap rule
    assert res["gjk_converged_fraction"] > 0.99
    assert res["exact_check_states_per_s"] > 0 and res["gjk_over_coal"] > 0


@pytest.mark.slow
def test_bench_guard_reports_latency_quantiles():
    rc, res = run_json(["bench", "guard", "--commands", "300"])
    assert rc == 0 and res["commands"] == 300
    for kind in ("uniform", "near_contact"):
        r = res[kind]
        assert 0 < r["p50_us"] <= r["p99_us"] <= r["max_us"]
        assert 0 < r["allowed_fraction"] < 1


@pytest.mark.slow
def test_bench_dlnet_recomputes_the_shipped_models_gjk_rate(robot):
    rc, res = run_json(["bench", "dlnet"])
    assert rc == 0
    for pair in robot.pairs:
        name = "-".join(pair)
        meta = load_model(model_path(robot, pair), robot, pair).metadata
        assert res["pairs"][name]["states"] == 13_162_421
        assert res["pairs"][name]["p"] == pytest.approx(meta["threshold"]["p"], abs=1e-6)


@pytest.mark.slow
def test_bench_paper_on_a_sample_has_equal_verdicts():
    rc, res = run_json(["bench", "paper", "--pair", "LF-RF", "--states", "600", "--no-progress"])
    assert rc == 0
    row = res["pairs"]["LF-RF"]
    assert row["states"] == 600 and row["verdict_mismatches"] == 0


def test_cli_errors_are_one_line(tmp_path):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli.main(["check", str(tmp_path / "missing.csv"), "--exact"])
    assert rc == 2
    assert err.getvalue().count("\n") == 1 and "missing.csv" in err.getvalue()
