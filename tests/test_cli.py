"""The `dlgjk` command line, every command run as a user runs it: exit codes, JSON
output checked against the library (exact_check) and against independent references
(coal's distances, Pinocchio for `bench urdf`), one-line errors."""

import contextlib
import io
import json
import pathlib

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import cli
from dlgjk_jax._src.bench.dlnet import grid_inputs
from dlgjk_jax._src.learning.dlnet import evaluate
from dlgjk_jax._src.learning.grids import dl_train_grid
from dlgjk_jax._src.learning.model_file import load_model, model_path

from .helpers import near_contact_states, path_file, run_cli, run_json
from .robot_files import ARMS, CHUNK


@pytest.mark.slow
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
def test_bench_motions_certifies_nothing_coal_finds_colliding():
    """The bench's own judge: coal at OMPL's discrete resolution, on the same motions."""
    rc, res = run_json(["bench", "motions", "--motions", "32"])
    assert rc == 0 and res["motions"] == 32
    (peer,) = res["peers"]
    assert peer["false_free"] == 0 and peer["states_checked"] >= 32
    assert 0 < res["certified"] <= peer["accepted"]
    assert res["certified_motions_per_s"] > 0 and peer["motions_per_s"] > 0


@pytest.mark.slow
def test_bench_dlnet_recomputes_the_shipped_models_gjk_rate(robot):
    """`bench dlnet --pair` over one pair's whole grid, both kernels; the other shipped
    models' P recomputed over their grids with the kernel in use."""
    rc, res = run_json(["bench", "dlnet", "--pair", "RF-RS"])
    assert rc == 0 and list(res["pairs"]) == ["RF-RS"]
    for pair in robot.pairs:
        name = "-".join(pair)
        model = load_model(model_path(robot, pair), robot, pair)
        grid = dl_train_grid(robot, pair)
        if name in res["pairs"]:
            row = res["pairs"][name]
            assert row["states"] == grid.size == 13_162_421
            assert row["p_model_file"] == model.metadata["threshold"]["p"]
            assert row["max_logit_difference"] <= row["rounding_slack"]
            p = row["p"]
        else:
            logits = evaluate(model.params, grid_inputs(model, grid), model.hidden)
            p = float(np.mean(np.asarray(logits) <= model.logit_k))
        # P recomputed by running the shipped network over the whole grid: 30 % +- 13 states
        assert p == pytest.approx(model.metadata["threshold"]["p"], abs=1e-6), name


@pytest.mark.slow
def test_bench_paper_on_a_sample_has_equal_verdicts():
    rc, res = run_json(["bench", "paper", "--pair", "LF-RF", "--states", "600", "--no-progress"])
    assert rc == 0
    row = res["pairs"]["LF-RF"]
    assert row["states"] == 600 and row["verdict_mismatches"] == 0


def test_cli_errors_are_one_line(tmp_path):
    rc, _, err = run_cli(["check", str(tmp_path / "missing.csv"), "--exact"])
    assert rc == 2
    assert err.count("\n") == 1 and "missing.csv" in err


@pytest.mark.slow
def test_cli_check_reads_a_path_file(robot, rng, tmp_path):
    q = np.concatenate(
        [
            rng.uniform(robot.lower, robot.upper, (40, robot.n_joints)),
            near_contact_states(robot, rng, 20),
        ]
    )
    path = tmp_path / "path.csv"
    order = rng.permutation(robot.n_joints)  # columns in any order, motor units
    motor = np.where(robot.is_prismatic.reshape(-1), q * 1000, np.degrees(q))
    lines = [",".join(robot.joint_names[i] for i in order)]
    lines += [",".join(f"{row[i]:.9g}" for i in order) for row in motor]
    path.write_text("\n".join(lines) + "\n")
    rc, out = run_json(["check", str(path), "--motor-units"])
    want = dlgjk_jax.exact_check(robot, q.astype(np.float32)).collision
    assert out["collision"] == want.astype(int).tolist()
    assert rc == (3 if want.any() else 0)
    assert sum(out["gjk_calls"].values()) < 3 * len(q)


@pytest.mark.slow
def test_demo_main_job(robot):
    rc, out = run_json(["demo"])
    assert rc == 0
    lf_rf, whole = out["systems"]
    assert lf_rf["pair_states"] == 800 and whole["pair_states"] == 2400
    for row in (lf_rf, whole):
        assert row["verdicts_equal"]
        assert 0 < row["gjk_calls_dlgjk"] < row["gjk_calls_global"]


@pytest.mark.slow
def test_cli_dataset_json_and_plot(coarse, tmp_path):
    out = tmp_path / "cli"
    args = ["dataset", "--robot", coarse.source, "--pair", "LF-RF", "--out", str(out)]
    args += ["--chunk-size", str(CHUNK), "--check-samples", "0", "--plot", "--json"]
    args += ["--no-progress"]
    rc, stdout, _ = run_cli(args)
    assert rc == 0
    (summary,) = json.loads(stdout)
    assert summary["states"] == 11 * 19 * 19 and summary["states_per_s"] > 0
    png = pathlib.Path(summary["plot"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    height, width, _ = matplotlib.image.imread(png).shape
    assert width > 2 * height  # a row of maps per Hvalue


@pytest.mark.slow
def test_dataset_and_train_for_a_urdf_robot(twin, tmp_path, capsys):
    robot = dlgjk_jax.load_robot(twin, arms=ARMS)
    arms = "left=l_*,right=r_upper,right=r_fore,right=r_finger"
    rc = cli.main(["dataset", "--robot", str(twin), "--arms", arms, "--samples", "3000",
                   "--out", str(tmp_path), "--no-progress", "--json"])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out)[0]
    data = np.load(out["path"])
    assert json.loads(str(data["metadata"]))["robot_fingerprint"] == robot.fingerprint
    res = dlgjk_jax.exact_check(robot, data["q"])
    assert robot.pairs[0] == ("left", "right")  # the default --pair: the first
    np.testing.assert_array_equal(data["collision"], res.pair_collision[:, 0])
    sizes = ["--train-states", "5000", "--calibrate-states", "20000", "--holdout-states", "5000"]
    rest = ["--epochs", "2", "--hidden", "16", "--out-dir", str(tmp_path), "--no-progress"]
    rc = cli.main(["train", "--robot", str(twin), "--arms", arms, *sizes, *rest, "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)[0]
    assert report["mode"] == "sampled" and report["holdout_states"] == 5000
    assert (
        load_model(report["model"], robot).metadata["statistical_bound"]["holdout_states"] == 5000
    )
    # A bound that misses --max-false-free-rate: exit 3, what to do, and no model.
    out_dir = tmp_path / "strict"
    rest[rest.index("--out-dir") + 1] = str(out_dir)
    strict = ["--max-false-free-rate", "1e-5"]  # 3 / 5000 held-out states is 6e-4
    rc = cli.main(["train", "--robot", str(twin), "--arms", arms, *sizes, *rest, *strict])
    err = capsys.readouterr().err
    assert rc == 3 and "--holdout-states" in err and "no model written" in err
    assert not list(out_dir.glob("*.dlnet"))


def test_train_names_held_out_false_free_verdicts():
    from dlgjk_jax._src.cli.train import _sampled_problem

    bound = {"false_free": 2, "holdout_states": 200_000, "false_free_rate_upper": 3e-5}
    assert "2 of 200,000 held-out" in _sampled_problem(bound, None)
    assert _sampled_problem({**bound, "false_free": 0}, None) is None
    assert "exceeds" in _sampled_problem({**bound, "false_free": 0}, 1e-5)


@pytest.mark.slow
def test_paper_mode_fails_verification_off_the_grid(coarse, coarse_data, tmp_path):
    """A paper-mode model is free on the grid only: `verify` counts its off-grid false
    "free" verdicts against it, and `train --mode paper` exits non-zero."""
    common = ["--robot", coarse.source, "--pair", "LF-RF", "--data", str(coarse_data.path.parent)]
    common += ["--samples", "2000", "--no-progress", "--json"]
    train = ["train", *common, "--mode", "paper", "--out-dir", str(tmp_path)]
    train += ["--epochs", "12", "--batch-size", "256"]
    rc, stdout, stderr = run_cli(train)
    (report,) = json.loads(stdout)
    check = report["verification"]
    assert check["grid_false_free"] == 0 and check["false_free"] > 0 and not check["ok"]
    assert rc == 1 and "NOT CERTIFIED" in stderr
    path = tmp_path / f"{coarse.name}_LF-RF.dlnet"
    with pytest.raises(dlgjk_jax.ModelError, match="grid-only"):
        dlgjk_jax.DLGJK(coarse, [load_model(path, coarse)], pairs=[("LF", "RF")])
    rc, stdout, _ = run_cli(["verify", *common, "--model", str(path)])
    assert rc == 1 and not json.loads(stdout)[0]["verification"]["ok"]


@pytest.mark.slow
def test_bench_urdf_agrees_with_pinocchio():
    pytest.importorskip("pinocchio", reason="Pinocchio is in the 'test' extra")
    args = ["bench", "urdf", "--robot", "example:baxter", "--states", "2048", "--boundary", "40"]
    rc, res = run_json(args)
    assert rc == 0
    baxter = dlgjk_jax.load_robot("example:baxter")  # the whole robot, its SRDF
    pairs = sum(len(baxter.collider_pairs(*p)) for p in baxter.pairs)
    assert res["collider_pairs"] == pairs == 519
    assert res["verdict_mismatches"] == 0 and res["false_free"] == 0
    assert res["original_false_free"] == 0 and res["original_geometry_pairs"] >= pairs
    assert res["exact_check_states_per_s"] > 0 and res["compute_distances_states_per_s"] > 0
    # the conservativeness, judged by the original geometry: no free state at our boundary
    # collides there, and the clearance of its colliding ends is that of near-contact states
    assert res["boundary_states"] == 40 and res["boundary_false_free"] == 0
    assert 0 <= res["false_alarm_fraction"] < 1
    clearance = [res[f"boundary_clearance_{k}_m"] for k in ("p50", "p90", "p99", "max")]
    assert clearance == sorted(clearance) and -1e-3 < clearance[0] and clearance[-1] < 0.1


@pytest.mark.slow
def test_segments_on_a_one_state_path(robot, tmp_path):
    q = dlgjk_jax.demo_path(robot)[:1]
    path = path_file(tmp_path / "one.csv", robot, q)
    rc, out, _ = run_cli(["check", str(path), "--segments", "--json", "--no-progress"])
    res = json.loads(out)
    assert res["states"] == 1 and res["segments_certified"] == 0
    assert rc == (3 if res["colliding_states"] else 0)


def test_figure_command_writes_a_png(tmp_path):
    out = tmp_path / "fig" / "home.png"
    rc, stdout, _ = run_cli(["figure", "--out", str(out)])
    assert rc == 0 and str(out) in stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_version_names_the_kernel(monkeypatch):
    """`dlgjk --version` says which GJK kernel checks run on (and why not native)."""
    for flag, kernel in (("0", "pure JAX"), ("1", None)):
        monkeypatch.setenv("DLGJK_NATIVE", flag)
        out = io.StringIO()
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as done:
            cli.main(["--version"])
        assert done.value.code == 0
        info = dlgjk_jax.backend_info()
        assert out.getvalue().startswith(f"dlgjk_jax {dlgjk_jax.__version__}; GJK kernel: ")
        assert (
            kernel or ("native" if info["kernel"] == "native" else "pure JAX")
        ) in out.getvalue()


def test_the_core_install_runs_the_cli_without_the_optional_extras():
    """`pip install -e .` (the README's first line) has none of the extras: the command
    line imports and runs with OMPL, Pinocchio, coal, viser and matplotlib absent, and a
    command that needs one says which extra."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "for m in ('ompl', 'pinocchio', 'coal', 'viser', 'matplotlib', 'yourdfpy', 'trimesh'):\n"
        "    sys.modules[m] = None\n"
        "from dlgjk_jax import cli\n"
        "assert cli.main(['robot', '--json']) == 0\n"
        "sys.exit(cli.main(['bench', 'trajopt', '--problems', '1']))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "planning" in out.stderr and out.stderr.count("\n") == 1, out.stderr
