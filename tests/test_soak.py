"""`dlgjk bench guard --soak`: the 50 Hz soak reports its figures, its verdicts agree
with exact_check (the independent judge, not the guard's first level), and a guard
too slow for the 20 ms period is reported as missing its deadlines."""

import time

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.bench.soak import WAITS, _Record, _run, soak_guard
from dlgjk_jax._src.bench.soak_path import PRISMATIC_SPEED, REVOLUTE_SPEED, soak_path
from dlgjk_jax._src.learning.guard import Guard

from .helpers import run_cli, run_json


@pytest.fixture(scope="module")
def guard(robot):
    return Guard.pretrained(robot)


@pytest.mark.slow
def test_soak_path_is_smooth_within_limits_and_crosses_contact(robot):
    q = soak_path(robot, 40.0, seed=3)
    assert q.shape == (2000, robot.n_joints) and q.dtype == np.float32
    assert (q >= robot.lower).all() and (q <= robot.upper).all()
    speed = np.abs(np.diff(q.astype(np.float64), axis=0)) * 50  # finite differences, SI/s
    limit = np.where(robot.is_prismatic, PRISMATIC_SPEED, REVOLUTE_SPEED)
    assert (speed <= limit * 1.001).all()
    assert (speed.max(0) > 0.5 * limit).any()  # it does move at speed
    res = dlgjk_jax.exact_check(robot, q[::5])
    assert res.collision.any() and (~res.collision).mean() > 0.5  # mostly free, not only
    assert (res.distance[~res.collision] < 0.01).any()  # passes close to contact


@pytest.mark.slow
def test_soak_reports_and_its_verdicts_agree_with_exact_check(robot, guard):
    res = soak_guard(robot, 2.0, warmup_s=0, verdict_every=1, seed=5, guard=guard)
    assert res.commands_sent == 100 and res.period_ms == 20
    assert 1.9 < res.wall_s < 2.5  # absolute release times: 50 Hz, no drift
    lat = res.latency
    assert 0 < lat["p50_us"] <= lat["p99_us"] <= lat["p999_us"] <= lat["max_us"]
    assert len(res.windows) == 10 and sum(w["commands"] for w in res.windows) == 100
    assert res.rss_start_mb > 0 and res.rss_growth_mb is not None
    assert set(res.bounds) == {
        "missed_deadlines",
        "rss_growth_mb",
        "false_free",
        "verdict_mismatches",
    }
    # the judge: exact_check on every command of the run, not only the bench's sample
    s = res.series
    truth = dlgjk_jax.exact_check(robot, s["commands"]).collision
    np.testing.assert_array_equal(s["allowed"], ~truth)
    assert truth.any() and (~truth).any()
    assert res.verdicts_checked == 100 and res.verdicts_colliding == int(truth.sum())
    assert res.false_free == 0 and res.verdict_mismatches == 0
    assert res.bounds["false_free"]["pass"] and res.bounds["verdict_mismatches"]["pass"]


@pytest.mark.slow
def test_a_guard_slower_than_the_period_misses_deadlines(robot, guard, monkeypatch):
    allow = guard.allow

    def slow(q, **kwargs):
        time.sleep(0.03)
        return allow(q, **kwargs)

    monkeypatch.setattr(guard, "allow", slow)
    res = soak_guard(robot, 2.0, warmup_s=0, verdict_every=1, seed=5, guard=guard)
    assert res.commands_sent == 100 and res.missed_deadlines == 100
    assert res.latency["p50_us"] > 30_000 and res.achieved_hz < 34
    assert len(res.misses) == 100 and min(m["latency_us"] for m in res.misses) > 30_000
    # absolute release times: the schedule falls behind by >= 10 ms a command, and says so
    assert res.missed_long_call + res.missed_late_start == 100
    assert res.misses[0]["late_us"] < res.misses[0]["latency_us"]
    assert res.misses[-1]["late_us"] > 99 * 10_000
    assert not res.bounds["missed_deadlines"]["pass"] and not res.passed


@pytest.mark.slow
def test_a_wrong_verdict_fails_the_bound(robot, guard, monkeypatch):
    """A guard that lets everything through is caught by exact_check's verdicts."""
    monkeypatch.setattr(guard, "allow", lambda q, **kwargs: True)
    res = soak_guard(robot, 2.0, warmup_s=0, verdict_every=1, seed=5, guard=guard)
    truth = dlgjk_jax.exact_check(robot, res.series["commands"]).collision
    assert res.false_free == res.verdict_mismatches == int(truth.sum()) > 0
    assert not res.bounds["false_free"]["pass"] and not res.passed


@pytest.mark.slow
def test_cli_soak_json_and_exit_code(tmp_path):
    rc, res = run_json(
        ["bench", "guard", "--soak", "1", "--warmup", "0.2", "--plot", str(tmp_path)]
    )
    assert rc == (0 if res["passed"] else 1) and res["commands_sent"] == 50
    assert res["verdict_every"] == 50 and res["verdicts_checked"] == 1  # commands 0, 50, ...
    assert "series" not in res and res["scheduling"]
    for key in ("missed_deadlines", "rss_growth_mb", "false_free", "latency", "windows"):
        assert key in res
    png = tmp_path / "guard_soak_latency.png"
    assert res["plot"] == str(png) and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args, message",
    [
        (["guard", "--soak", "0.001"], "shorter than one 20 ms period"),
        (["guard", "--soak", "1", "--rt-priority", "100"], "priorities are 1 to 99"),
    ],
)
def test_cli_soak_bad_options_are_one_line_errors(args, message):
    rc, out, err = run_cli(["bench", *args])
    assert rc == 2 and out == "" and message in err and len(err.strip().splitlines()) == 1


def test_soak_flags_belong_to_bench_guard_alone(capsys):
    """Each benchmark parses its own flags: --soak given to bench gjk is refused by
    argparse, in one line, before any work."""
    from dlgjk_jax import cli

    with pytest.raises(SystemExit) as stop:
        cli.main(["bench", "gjk", "--soak", "1"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "unrecognized arguments: --soak 1" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("wait", WAITS)
def test_each_wait_starts_every_command_at_or_after_its_release(wait):
    """The loop's pacing, timed by the clock it uses: no command starts before its
    absolute release time, and none drifts (20 commands at 100 Hz in about 0.2 s)."""
    rec = _Record(20)
    t0 = time.perf_counter() + 0.01
    _run(lambda q: True, np.zeros((20, 1)), 0.01, t0, rec, wait)
    assert (rec.late >= 0).all(), rec.late.min()
    assert np.median(rec.late) < 0.005  # started on time, not a period late
    assert 0.19 <= time.perf_counter() - t0 < 0.35


def test_cli_wait_choices_are_the_loop_waits(capsys):
    from dlgjk_jax.cli import build_parser

    for wait in WAITS:
        assert build_parser().parse_args(["bench", "guard", "--wait", wait]).wait == wait
    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", "guard", "--wait", "nap"])
    assert ", ".join(repr(w) for w in WAITS) in capsys.readouterr().err
