"""The persistent compilation cache: where it lives, how it is turned off, that a
damaged entry is never loaded, and that processes sharing it get the verdicts of an
uncached run (coal judges those verdicts in test_exact_check.py)."""

import json
import os
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src import compilation_cache
from dlgjk_jax.judges import coal_pair_distances

from .helpers import path_file, run_cli


def test_cache_folder_is_the_users_never_the_working_tree(monkeypatch, tmp_path):
    monkeypatch.delenv("DLGJK_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compilation_cache.cache_dir() == tmp_path / "xdg" / "dlgjk_jax" / "xla"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert compilation_cache.cache_dir() == pathlib.Path.home() / ".cache" / "dlgjk_jax" / "xla"
    monkeypatch.setenv("DLGJK_CACHE_DIR", str(tmp_path / "mine"))
    assert compilation_cache.cache_dir() == tmp_path / "mine"
    assert not str(compilation_cache.cache_dir()).startswith(os.getcwd() + os.sep)


@pytest.mark.parametrize("value", ["0", "off", "False", "no"])
def test_cache_can_be_turned_off(monkeypatch, tmp_path, value):
    monkeypatch.setenv("DLGJK_COMPILATION_CACHE", value)
    assert dlgjk_jax.enable_compilation_cache(tmp_path / "c") is None
    assert not (tmp_path / "c").exists()


def test_min_compile_seconds_is_read_from_the_environment(monkeypatch):
    for text, value in (("", compilation_cache.MIN_COMPILE_SECONDS), ("0", 0.0), (" 0.25 ", 0.25)):
        monkeypatch.setenv("DLGJK_CACHE_MIN_COMPILE_SECONDS", text)
        assert compilation_cache.min_compile_seconds() == value
    for bad in ("-1", "nan", "inf", "soon"):
        monkeypatch.setenv("DLGJK_CACHE_MIN_COMPILE_SECONDS", bad)
        with pytest.raises(ValueError, match="DLGJK_CACHE_MIN_COMPILE_SECONDS .* got"):
            compilation_cache.min_compile_seconds()
        rc, out, err = run_cli(["robot"])  # refused before the cache is touched
        assert rc == 2 and not out and err.count("\n") == 1
        assert "DLGJK_CACHE_MIN_COMPILE_SECONDS" in err and repr(bad) in err


def _check(robot, q):
    return dlgjk_jax.exact_check(robot, q, pairs=[("LF", "RF")], chunk_size=64)


def test_damaged_exported_kernel_is_never_loaded(robot, monkeypatch, tmp_path):
    """Every byte of a cached kernel is covered by its checksum: a flipped byte (or a
    truncated file) is re-exported, and the verdicts stay coal's."""
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    q = np.random.default_rng(3).uniform(*robot.sample_range, (40, robot.n_joints))
    q = q.astype(np.float32)
    compilation_cache._MEMO.clear()
    first = _check(robot, q)
    files = sorted((tmp_path / "exported").glob("exact_check-*"))
    assert files, "exact_check was not exported to the cache folder"
    for damage in ("flip", "truncate"):
        for f in files:
            blob = bytearray(f.read_bytes())
            if damage == "flip":
                blob[len(blob) // 2] ^= 0x40
            else:
                blob = blob[: len(blob) // 3]
            f.write_bytes(bytes(blob))
        compilation_cache._MEMO.clear()
        again = _check(robot, q)
        np.testing.assert_array_equal(again.collision, first.collision)
        for f in files:  # re-exported whole
            blob = f.read_bytes()
            assert blob[:64].decode() == compilation_cache.hashlib.sha256(blob[64:]).hexdigest()
    jax.config.update("jax_compilation_cache_dir", os.environ["DLGJK_CACHE_DIR"])
    compilation_cache._MEMO.clear()
    # the verdicts themselves, judged by coal (float64 poses) away from contact
    lf_rf = robot.pairs.index(("LF", "RF"))
    for i in range(0, len(q), 4):
        d = coal_pair_distances(robot, q[i])[lf_rf]
        if abs(d) > 1e-4:
            assert bool(first.collision[i]) == (d <= 0), i


@pytest.mark.slow
def test_processes_sharing_a_cold_cache_agree_with_an_uncached_run(robot, tmp_path):
    """Two `dlgjk check` processes started together on one empty cache folder, then a
    third on the warm folder: each prints the verdicts of a run without the cache."""
    rng = np.random.default_rng(8)
    path = path_file(
        tmp_path / "path.csv", robot, rng.uniform(*robot.sample_range, (300, robot.n_joints))
    )
    cmd = [sys.executable, "-m", "dlgjk_jax.cli", "check", str(path), "--exact", "--json"]
    env = dict(os.environ, DLGJK_CACHE_DIR=str(tmp_path / "shared"))
    procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    outs.append(subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True).stdout)
    off = dict(os.environ, DLGJK_COMPILATION_CACHE="0")
    reference = subprocess.run(cmd, env=off, stdout=subprocess.PIPE, text=True).stdout
    assert len(json.loads(reference)["collision"]) == 300
    assert all(o == reference for o in outs)
    assert list((tmp_path / "shared" / "exported").glob("exact_check-*"))
