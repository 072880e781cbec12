"""Motor grids, the DL-Train reduction check, and dataset files: contents against
coal, kill-and-resume bit for bit, two host devices, corruption and wrong robots."""

import os
import subprocess
import sys
import textwrap
import time
import tomllib

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.learning import dataset as ds
from dlgjk_jax._src.learning import grids, reduction
from dlgjk_jax._src.robots.toml_reader import robot_from_dict
from dlgjk_jax.judges import coal_pair_distances

from .helpers import ENV, assert_same_data, dataset_args, hold_locks, start_cli
from .robot_files import CHUNK, SHIPPED, coarse_toml

ATOL_M = 5e-5  # float32 GJK on metre-scale colliders


def test_grids_come_from_the_robot_file(robot, coarse):
    train = grids.dl_train_grid(robot, "LF-RF")
    assert train.shape == (101, 361, 361) and train.size == 13_162_421  # paper: ~13.2 million
    h = train.axes[0]
    assert h.values(0) == pytest.approx(-0.5) and h.values(100) == pytest.approx(0.5)
    assert train.axes[1].values(360) == pytest.approx(np.pi / 2)
    assert grids.space_col_grid(robot, "LF-RF").size == 51 * 361 * 51 * 361  # ~339 million
    assert grids.dl_train_grid(coarse, "RF-RS").shape == (11, 19, 19)
    bad = tomllib.loads(SHIPPED.read_text().replace("step = 0.5", "step = 0.7", 1))
    with pytest.raises(ValueError, match=r"LS\.shoulder.*does not divide"):
        grids.dl_train_grid(robot_from_dict(bad), "LF-LS")


@pytest.mark.parametrize("kind", ["dl-train", "space-col"])
def test_configurations_have_their_grid_coordinates(robot, kind, rng):
    grid = (grids.dl_train_grid if kind == "dl-train" else grids.space_col_grid)(robot, "LF-LS")
    flat = rng.integers(0, grid.size, 5000)
    q = grid.configurations(robot, flat, np.float64)
    assert (q >= robot.lower).all() and (q <= robot.upper).all()
    # Independent route: reduced coordinates of the configuration vs of the indices.
    np.testing.assert_allclose(
        dlgjk_jax.reduced_coordinates(robot, "LF-LS", q), grid.reduced(flat), atol=1e-12
    )
    steps = (q - robot.lower) / robot.step
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)  # on the motor grid


@pytest.mark.slow
def test_reduction_check_passes_and_catches_tilted_lift(coarse):
    report = grids.check_reduction(coarse, "LF-RF", samples=256)
    assert report.max_abs_diff_m <= grids.REDUCTION_ATOL_M
    data = tomllib.loads(coarse_toml())
    lf = next(a for a in data["arms"] if a["name"] == "LF")
    lf["base"] = {"rpy": [0.0, 3.0, 0.0]}  # LF's lift axis tilted by 3 degrees
    with pytest.raises(reduction.ReductionError, match="not parallel"):
        grids.check_reduction(robot_from_dict(data), "LF-RF", samples=256)


def test_dataset_distances_match_coal(coarse, coarse_data, rng):
    assert coarse_data.distance.shape == (11, 19, 19) and coarse_data.distance.dtype == np.float32
    flat = rng.choice(coarse_data.grid.size, 60, replace=False)
    q = coarse_data.grid.configurations(coarse, flat, np.float64)
    pair = coarse.pair_index("LF-RF")
    ref = np.array([coal_pair_distances(coarse, x)[pair] for x in q])
    got = coarse_data.distance.reshape(-1)[flat]
    np.testing.assert_allclose(got, np.maximum(ref, 0), atol=ATOL_M)
    collide = coarse_data.collision.reshape(-1)[flat]
    assert not (~collide & (ref <= 0)).any(), "a false 'free' label"
    assert collide.any() and (~collide).any()
    free = coarse_data.free(margin=0.05).reshape(-1)[flat]
    assert (ref[free] > 0.05).all()


def test_metadata(coarse, coarse_data):
    meta = coarse_data.metadata
    assert meta["robot"] == "four_arm" and meta["robot_fingerprint"] == coarse.fingerprint
    assert meta["pair"] == "LF-RF" and meta["states"] == 11 * 19 * 19
    assert [a["name"] for a in meta["grid"]["axes"]] == ["Hvalue", "LF.shoulder", "RF.shoulder"]
    assert meta["units"]["distance"] == "m" and meta["dlgjk_version"] == dlgjk_jax.__version__
    assert meta["gjk"]["iterations"] >= 16 and meta["wall_time_s"] > 0
    assert 0 < meta["distance_error_bound_m"] < 1e-4


@pytest.mark.slow
def test_space_col_reduces_to_dl_train(coarse, coarse_data, tmp_path):
    """Over the whole coarse Space-Col grid, each state's distance equals the DL-Train
    distance of its [Hvalue, shoulder_a, shoulder_b]."""
    path = ds.build_dataset(
        coarse, "LF-RF", tmp_path, space_col=True, chunk_size=CHUNK, check_samples=0, progress=False
    )
    space = ds.load_dataset(path, coarse)
    assert space.grid.shape == (6, 19, 6, 19)
    i_a, s_a, i_b, s_b = np.indices(space.grid.shape)
    train = coarse_data.distance[i_a - i_b + 5, s_a, s_b]
    np.testing.assert_allclose(space.distance, train, atol=ATOL_M)


@pytest.mark.slow
def test_killed_cli_resumes_bit_for_bit(coarse, coarse_data, tmp_path):
    """SIGKILL `dlgjk dataset` after 1, 3 and 5 of its 8 chunks and half way through
    writing the .npz; no torn dataset is ever loadable, the resumed one is exact."""
    final = ds.dataset_path(tmp_path, coarse, "LF-RF")
    chunks = final.with_suffix(".partial") / "chunks"
    for kill_after, done in ((1, 1), (2, 3), (2, 5), (0, 8)):
        run = start_cli(kill_after, dataset_args(coarse, tmp_path), stderr=subprocess.PIPE)
        _, err = run.communicate(timeout=600)
        assert run.returncode == -9, err.decode()[-2000:]
        assert len(list(chunks.glob("*.npz"))) == done
        with pytest.raises(ds.DatasetError, match="no such dataset"):
            ds.load_dataset(final, coarse)
    (torn,) = tmp_path.glob(f".{final.name}.*.tmp")  # the half-written .npz
    with pytest.raises(ds.DatasetError, match="not a readable dataset"):
        ds.load_dataset(torn, coarse)
    with pytest.raises(ds.DatasetError, match="chunk_size"):
        ds.build_dataset(coarse, "LF-RF", tmp_path, chunk_size=CHUNK * 2, progress=False)
    path = ds.build_dataset(
        coarse, "LF-RF", tmp_path, chunk_size=CHUNK, check_samples=0, progress=False
    )
    assert_same_data(path, coarse, coarse_data)
    assert not final.with_suffix(".partial").exists() and not torn.exists()


def _interrupted_build(robot, out, chunks: int, **kw):
    """Build until `chunks` chunk files exist, then stop (an exception, in process)."""

    def stop(done, total):
        if done >= chunks:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ds.build_dataset(robot, "LF-RF", out, chunk_size=CHUNK, progress=False, on_chunk=stop, **kw)


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


DAMAGE = {  # file in the .partial folder -> what resume says (None: recomputed, a warning)
    "config.json": r"config\.json: damaged \(JSONDecodeError",
    "elapsed.0.json": None,
    "reduction.json": None,  # slow: the reduction check is run again
    "chunks/000001.npz": None,
    "no config.json": r"config\.json: missing, but .* holds files",
}


@pytest.mark.parametrize(
    "damaged",
    [pytest.param(k, marks=pytest.mark.slow) if k == "reduction.json" else k for k in DAMAGE],
)
def test_damaged_partial_run(coarse, coarse_data, tmp_path, damaged):
    """A damaged file in a killed run's folder: a clear error naming it or a warning and
    a recomputation, and --restart always succeeds; the dataset stays exact."""
    samples = 64 if damaged == "reduction.json" else 0
    _interrupted_build(coarse, tmp_path, 3, check_samples=samples)
    partial = ds.dataset_path(tmp_path, coarse, "LF-RF").with_suffix(".partial")
    if damaged == "no config.json":
        (partial / "config.json").unlink()
    else:
        _truncate(partial / damaged)
    resume = dict(chunk_size=CHUNK, check_samples=samples, progress=False)
    if DAMAGE[damaged] is None:
        with pytest.warns(UserWarning, match=damaged.split("/")[-1].replace(".", r"\.")):
            path = ds.build_dataset(coarse, "LF-RF", tmp_path, **resume)
    else:
        with pytest.raises(ds.DatasetError, match=DAMAGE[damaged]):
            ds.build_dataset(coarse, "LF-RF", tmp_path, **resume)
        path = ds.build_dataset(coarse, "LF-RF", tmp_path, restart=True, **resume)
    data = assert_same_data(path, coarse, coarse_data)
    if samples:
        assert data.metadata["reduction_check"]["samples"] == samples
    assert not partial.exists()


@pytest.mark.slow
def test_two_runs_into_one_out(coarse, coarse_data, tmp_path):
    """A second `dlgjk dataset` on a dataset being built refuses at once with one line
    (exit code 2) and leaves the first to finish a good dataset."""
    go = tmp_path / "go"
    out = tmp_path / "out"
    first = start_cli(-1, dataset_args(coarse, out), wait_for=go, stderr=subprocess.PIPE)
    config = ds.dataset_path(out, coarse, "LF-RF").with_suffix(".partial") / "config.json"
    deadline = time.monotonic() + 300
    while not config.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert config.exists(), first.communicate()[1].decode()[-2000:]
    second = subprocess.run(
        [sys.executable, "-m", "dlgjk_jax.cli", *dataset_args(coarse, out)],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert second.returncode == 2
    (line,) = second.stderr.strip().splitlines()
    assert "another dlgjk dataset run (process index 0) is building" in line
    go.touch()
    _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err.decode()[-2000:]
    assert_same_data(ds.dataset_path(out, coarse, "LF-RF"), coarse, coarse_data)


def test_lock_is_per_process_index(coarse, tmp_path):
    """Another process holding index 1's lock (`NAME.partial.1.lock`) refuses index 1,
    not index 0."""
    from dlgjk_jax._src.files import LockedError
    from dlgjk_jax._src.learning.partial_run import process_lock

    final = ds.dataset_path(tmp_path, coarse, "LF-RF")
    holder = hold_locks([final.with_suffix(".partial.1.lock")])
    try:
        with pytest.raises(LockedError, match=r"process index 1\) is building"):
            with process_lock(final, 1):
                pass
        with process_lock(final, 0):
            pass
    finally:
        holder.communicate(b"", timeout=60)
    with process_lock(final, 1):  # released when its holder ended
        pass


def test_dataset_refuses_zero_samples_and_chunks(capsys):
    from dlgjk_jax.cli import build_parser

    for option in ("--samples", "--chunk-size", "--num-processes"):
        with pytest.raises(SystemExit) as stop:
            build_parser().parse_args(["dataset", option, "0"])
        assert stop.value.code == 2
        assert "0 must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_two_host_devices_give_the_same_dataset(coarse, coarse_data, tmp_path):
    code = textwrap.dedent(f"""
        import sys, jax, dlgjk_jax
        from dlgjk_jax._src.learning.dataset import build_dataset
        assert jax.device_count() == 2, jax.devices()
        build_dataset(dlgjk_jax.load_robot(sys.argv[1]), "LF-RF", sys.argv[2],
                      chunk_size={CHUNK}, check_samples=0, progress=False)
    """)
    env = dict(
        os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu"
    )
    subprocess.run(
        [sys.executable, "-c", code, coarse.source, str(tmp_path)],
        env=env,
        check=True,
        timeout=600,
        capture_output=True,
    )
    two = ds.load_dataset(ds.dataset_path(tmp_path, coarse, "LF-RF"), coarse)
    assert two.metadata["devices"] == 2
    np.testing.assert_array_equal(two.collision, coarse_data.collision)
    np.testing.assert_allclose(two.distance, coarse_data.distance, atol=1e-6)


def test_load_rejects_other_robot_and_corruption(robot, coarse, coarse_data, tmp_path):
    with pytest.raises(ds.DatasetError, match="fingerprint"):
        ds.load_dataset(coarse_data.path, robot)
    raw = bytearray(coarse_data.path.read_bytes())
    flipped = tmp_path / "flipped.npz"
    raw[len(raw) // 2] ^= 0xFF
    flipped.write_bytes(bytes(raw))
    with pytest.raises(ds.DatasetError, match="flipped.npz"):
        ds.load_dataset(flipped, coarse)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(coarse_data.path.read_bytes()[:5000])
    with pytest.raises(ds.DatasetError, match="cut.npz"):
        ds.load_dataset(cut, coarse)
    with pytest.raises(ds.DatasetError, match="no such"):
        ds.load_dataset(tmp_path / "missing.npz")
