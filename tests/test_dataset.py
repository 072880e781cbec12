"""Motor grids, the DL-Train reduction check, and dataset files: contents against
coal, kill-and-resume bit for bit, two host devices, corruption and wrong robots."""

import os
import subprocess
import sys
import textwrap
import tomllib

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax.learning import dataset as ds
from dlgjk_jax.learning import grids, reduction
from dlgjk_jax.robots.toml_reader import robot_from_dict
from dlgjk_jax.testing import coal_pair_distances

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


KILLED_RUN = (
    """
import os, signal, sys
import dlgjk_jax
from dlgjk_jax.learning.dataset import build_dataset

def stop_half_way(done, total):
    if done >= total // 2:
        os.kill(os.getpid(), signal.SIGKILL)

robot = dlgjk_jax.load_robot(sys.argv[1])
build_dataset(robot, "LF-RF", sys.argv[2], chunk_size=%d, check_samples=0, progress=False,
              on_chunk=stop_half_way)
"""
    % CHUNK
)


@pytest.mark.slow
def test_killed_run_resumes_bit_for_bit(coarse, coarse_data, tmp_path):
    run = subprocess.run(
        [sys.executable, "-c", KILLED_RUN, coarse.source, str(tmp_path)],
        env=dict(os.environ, JAX_PLATFORMS="cpu"),
        capture_output=True,
        timeout=600,
    )
    assert run.returncode == -9, run.stderr.decode()[-2000:]
    partial = ds.dataset_path(tmp_path, coarse, "LF-RF").with_suffix(".partial")
    done = np.load(partial / "done.npy")
    assert 0 < done.sum() < len(done)
    with pytest.raises(ds.DatasetError, match="chunk_size"):
        ds.build_dataset(coarse, "LF-RF", tmp_path, chunk_size=CHUNK * 2, progress=False)
    path = ds.build_dataset(
        coarse, "LF-RF", tmp_path, chunk_size=CHUNK, check_samples=0, progress=False
    )
    resumed = ds.load_dataset(path, coarse)
    assert resumed.distance.tobytes() == coarse_data.distance.tobytes()
    assert resumed.collision.tobytes() == coarse_data.collision.tobytes()
    assert resumed.metadata["sha256"] == coarse_data.metadata["sha256"]
    assert not partial.exists()


@pytest.mark.slow
def test_two_host_devices_give_the_same_dataset(coarse, coarse_data, tmp_path):
    code = textwrap.dedent(f"""
        import sys, jax, dlgjk_jax
        from dlgjk_jax.learning.dataset import build_dataset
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
