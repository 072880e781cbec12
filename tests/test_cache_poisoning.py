"""A poisoned or untrustworthy compilation cache never gives a verdict: another robot's
exported kernel copied under this robot's key is re-exported (with a warning), and a
folder other users can write, a read-only one or a full disk gives one warning and
uncached runs. Every verdict is judged by coal."""

import errno
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tomllib
import warnings

import jax
import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src import compilation_cache
from dlgjk_jax._src.robots.toml_reader import robot_from_dict
from dlgjk_jax.judges import coal_pair_distances

CONTACT_M = 1e-3  # 1 mm: far above float32 GJK's error and exact_check's 1e-5 m free tolerance
MOVE_MM = 100.0  # LF's base moved this far towards RF (+y; LF sits at y = -125 mm, RF at +125)
N_STATES = 64  # one chunk; enough for several states where the two robots disagree


@pytest.fixture
def cache_folder(tmp_path, monkeypatch):
    """A fresh cache folder for this test: `DLGJK_CACHE_DIR` and JAX's cache folder
    point at it, the in-process memos are empty, and JAX's configuration is restored
    afterwards (the suite's other tests share this process under xdist)."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("DLGJK_CACHE_DIR", str(folder))
    monkeypatch.setattr(compilation_cache, "_FOLDERS", {}, raising=False)
    saved_dir = jax.config.jax_compilation_cache_dir
    saved_enable = jax.config.jax_enable_compilation_cache
    compilation_cache._MEMO.clear()
    try:
        yield folder
    finally:
        compilation_cache._MEMO.clear()
        jax.config.update("jax_compilation_cache_dir", saved_dir)
        if jax.config.jax_enable_compilation_cache != saved_enable:
            from jax.experimental.compilation_cache import compilation_cache as xla_cache

            jax.config.update("jax_enable_compilation_cache", saved_enable)
            xla_cache.reset_cache()  # the next compilation opens the restored folder


def _moved_robot():
    """four_arm with LF's base `MOVE_MM` nearer RF."""
    shipped = dlgjk_jax.load_robot("four_arm")
    data = tomllib.loads(pathlib.Path(shipped.source).read_text())
    lf = next(arm for arm in data["arms"] if arm["name"] == "LF")
    assert "base" not in lf
    lf["base"] = {"xyz": [0.0, MOVE_MM, 0.0]}
    return robot_from_dict(data, source="four_arm with LF moved 100 mm towards RF")


def _coal(robot, q):
    """(n, n_pairs) coal distances, metres."""
    return np.array([coal_pair_distances(robot, x) for x in q])


def _assert_coals_verdicts(robot, q, result, pairs=None):
    """Every checked arm pair (`pairs`, default all) coal finds colliding is called
    colliding, and every one coal finds more than `CONTACT_M` apart is called free."""
    d = _coal(robot, q)[:, [robot.pairs.index(p) for p in pairs or robot.pairs]]
    got = np.asarray(result.pair_collision)
    assert got[d <= 0].all(), "a colliding arm pair was called free"
    assert not got[d > CONTACT_M].any(), "a free arm pair was called colliding"


def _cache_warnings(caught):
    return [w for w in caught if issubclass(w.category, compilation_cache.CacheWarning)]


def test_another_robots_kernel_under_this_robots_key_is_never_run(robot, cache_folder):
    """The red team's attack: robot A's exported `exact_check` copied over robot B's
    (LF 100 mm nearer RF) gave B's states A's 'free'. Now B's verdicts stay coal's,
    one warning names the file, and B's own kernel is exported over it."""
    moved = _moved_robot()
    assert moved.fingerprint != robot.fingerprint
    q = np.random.default_rng(20).uniform(*moved.sample_range, (N_STATES, moved.n_joints))
    q = q.astype(np.float32)
    d_shipped, d_moved = _coal(robot, q).min(1), _coal(moved, q).min(1)
    disagree = (d_moved <= 0) & (d_shipped > CONTACT_M)
    assert disagree.sum() >= 3, "too few states collide on the moved robot only"

    assert dlgjk_jax.enable_compilation_cache(cache_folder) == cache_folder
    exported = cache_folder / "exported"
    dlgjk_jax.exact_check(robot, q)
    (file_shipped,) = exported.glob("exact_check-*")
    dlgjk_jax.exact_check(moved, q)
    (file_moved,) = set(exported.glob("exact_check-*")) - {file_shipped}

    shutil.copyfile(file_shipped, file_moved)  # the poisoned cache
    compilation_cache._MEMO.clear()  # a new process
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = dlgjk_jax.exact_check(moved, q)
    assert result.collision[disagree].all(), "another robot's kernel called a collision free"
    _assert_coals_verdicts(moved, q, result)
    (warning,) = _cache_warnings(caught)
    assert str(file_moved) in str(warning.message) and "again" in str(warning.message)
    assert file_moved.read_bytes() != file_shipped.read_bytes()  # re-exported over it

    compilation_cache._MEMO.clear()  # the re-exported file is B's own: loaded silently
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = dlgjk_jax.exact_check(moved, q)
    assert not _cache_warnings(caught)
    np.testing.assert_array_equal(again.pair_collision, result.pair_collision)


def test_a_kernel_file_with_other_input_shapes_is_never_run(robot, cache_folder):
    """A file whose key text is right but whose program takes other inputs (a forged
    or mixed-up file) is refused by the deserialized program's own input shapes."""
    assert dlgjk_jax.enable_compilation_cache(cache_folder) == cache_folder
    q = np.random.default_rng(21).uniform(*robot.sample_range, (N_STATES, robot.n_joints))
    q = q.astype(np.float32)
    dlgjk_jax.exact_check(robot, q, pairs=[("LF", "RF")], chunk_size=32)
    dlgjk_jax.exact_check(robot, q[:16], pairs=[("LF", "RF")], chunk_size=16)
    big, small = sorted(
        (cache_folder / "exported").glob("exact_check-*"), key=lambda p: -p.stat().st_size
    )
    prefix = compilation_cache._MAGIC
    key_of = {}
    for f in (big, small):
        body = f.read_bytes()[64:]
        length, _, rest = body[len(prefix) :].partition(b"\n")
        key_of[f] = (rest[: int(length)], rest[int(length) :])
    key_big, _ = key_of[big]
    _, program_small = key_of[small]
    body = prefix + b"%d\n" % len(key_big) + key_big + program_small  # checksum is right
    big.write_bytes(compilation_cache.hashlib.sha256(body).hexdigest().encode() + body)
    compilation_cache._MEMO.clear()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = dlgjk_jax.exact_check(robot, q, pairs=[("LF", "RF")], chunk_size=32)
    (warning,) = _cache_warnings(caught)
    assert str(big) in str(warning.message) and "inputs" in str(warning.message)
    _assert_coals_verdicts(robot, q, result, [("LF", "RF")])


@pytest.mark.parametrize("writable", ["folder", "exported"])
def test_a_folder_others_can_write_is_refused_with_one_warning(robot, cache_folder, writable):
    """A cache folder (or its `exported` subfolder) writable by the group is refused:
    one warning naming it and `chmod go-w`, nothing written or read there (JAX's cache
    neither), coal's verdicts."""
    (cache_folder / "exported").mkdir(parents=True)
    target = cache_folder if writable == "folder" else cache_folder / "exported"
    target.chmod(0o775)
    q = np.random.default_rng(22).uniform(*robot.sample_range, (40, robot.n_joints))
    q = q.astype(np.float32)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert dlgjk_jax.enable_compilation_cache(cache_folder) is None
        jax.config.update("jax_compilation_cache_dir", str(cache_folder))  # set by hand
        results = [
            dlgjk_jax.exact_check(robot, q, pairs=[("LF", "RF")], chunk_size=16)
            for _ in range(2)  # 3 chunks of two sizes, twice
        ]
    (warning,) = _cache_warnings(caught)
    assert f"chmod go-w {target}" in str(warning.message)
    assert not list((cache_folder / "exported").iterdir())
    assert not jax.config.jax_enable_compilation_cache  # nor JAX's cache, set there by hand
    _assert_coals_verdicts(robot, q, results[0], [("LF", "RF")])
    np.testing.assert_array_equal(results[1].collision, results[0].collision)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="needs chown")
def test_another_users_folder_is_refused(robot, cache_folder):
    cache_folder.mkdir()
    os.chown(cache_folder, 65534, 65534)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert dlgjk_jax.enable_compilation_cache(cache_folder) is None
    (warning,) = _cache_warnings(caught)
    assert str(cache_folder) in str(warning.message) and "uid 65534" in str(warning.message)


def _refuse_writes(folder):
    raise PermissionError(errno.EACCES, "Permission denied")


def test_a_read_only_folder_gives_one_warning_and_coals_verdicts(robot, cache_folder, monkeypatch):
    """A read-only cache folder: one warning naming it and the fix, JAX's cache not
    turned on there (no warning per kernel), and the verdicts of an uncached run."""
    (cache_folder / "exported").mkdir(parents=True)
    for f in (cache_folder / "exported", cache_folder):
        f.chmod(0o555)
    if os.geteuid() == 0:  # root writes through modes: make the write probe fail as they would
        monkeypatch.setattr(compilation_cache, "_probe_write", _refuse_writes)
    q = np.random.default_rng(23).uniform(*robot.sample_range, (40, robot.n_joints))
    q = q.astype(np.float32)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert dlgjk_jax.enable_compilation_cache() is None  # $DLGJK_CACHE_DIR
            jax.config.update("jax_compilation_cache_dir", str(cache_folder))  # set by hand
            result = dlgjk_jax.exact_check(robot, q, chunk_size=16)
            dlgjk_jax.exact_check(robot, q[:8], chunk_size=16)
    finally:
        for f in (cache_folder, cache_folder / "exported"):
            f.chmod(0o700)  # so pytest can remove it
    (warning,) = _cache_warnings(caught)
    message = str(warning.message)
    assert str(cache_folder) in message and "not writable" in message
    assert "DLGJK_CACHE_DIR" in message and "\n" not in message
    assert not [w for w in caught if "persistent compilation cache" in str(w.message)]
    _assert_coals_verdicts(robot, q, result)


_READ_ONLY_RUN = """
import json, sys, numpy as np, dlgjk_jax
assert dlgjk_jax.enable_compilation_cache() is None
robot = dlgjk_jax.load_robot("four_arm")
q = np.array(json.loads(sys.argv[1]), np.float32)
print(json.dumps(dlgjk_jax.exact_check(robot, q, chunk_size=16).pair_collision.tolist()))
"""


def _read_only(folder: pathlib.Path, argv: list[str]) -> list[str]:
    """`argv` run with `folder` read-only: mode 0o555, or for root (who writes through
    modes) a read-only bind mount in a mount namespace of its own (skipped without)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return argv
    mount = f"mount --bind {folder} {folder} && mount -o remount,bind,ro {folder}"
    wrapped = ["unshare", "-m", "sh", "-c", mount + ' && exec "$@"', "sh"]
    probe = subprocess.run(wrapped + ["touch", str(folder / "x")], capture_output=True)
    if probe.returncode == 0 or b"Read-only" not in probe.stderr:
        pytest.skip("no read-only bind mount here (unshare -m, mount)")
    return wrapped + argv


def test_a_read_only_folder_is_one_line_in_a_fresh_process(robot, tmp_path):
    """`dlgjk_jax` on a truly read-only cache folder: one line on stderr (JAX's cache
    is not turned on there, so it does not warn for every kernel), coal's verdicts."""
    folder = tmp_path / "cache"
    (folder / "exported").mkdir(parents=True)
    q = np.random.default_rng(25).uniform(*robot.sample_range, (40, robot.n_joints))
    q = q.astype(np.float32)
    argv = _read_only(folder, [sys.executable, "-c", _READ_ONLY_RUN, json.dumps(q.tolist())])
    env = dict(os.environ, DLGJK_CACHE_DIR=str(folder))
    try:
        run = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    finally:
        folder.chmod(0o700)  # so pytest can remove it
    assert run.returncode == 0, run.stderr
    lines = [line for line in run.stderr.splitlines() if "Warning" in line]
    assert len(lines) == 1 and "CacheWarning" in lines[0], run.stderr
    assert f"compilation cache {folder} is not writable" in lines[0]
    d = _coal(robot, q)
    got = np.array(json.loads(run.stdout))
    assert got[d <= 0].all() and not got[d > CONTACT_M].any()


def test_a_full_disk_mid_run_gives_one_warning_and_goes_on_uncached(
    robot, cache_folder, monkeypatch
):
    def full(path, *args):
        raise OSError(errno.ENOSPC, "No space left on device")

    assert dlgjk_jax.enable_compilation_cache(cache_folder) == cache_folder
    monkeypatch.setattr(compilation_cache, "write_keyed", full)
    q = np.random.default_rng(24).uniform(*robot.sample_range, (40, robot.n_joints))
    q = q.astype(np.float32)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = dlgjk_jax.exact_check(robot, q, chunk_size=16)  # 3 chunks, 2 kernels
        dlgjk_jax.exact_check(robot, q, pairs=[("LF", "RF")], chunk_size=16)
    (warning,) = _cache_warnings(caught)
    assert str(cache_folder) in str(warning.message) and "No space" in str(warning.message)
    assert not [w for w in caught if "persistent compilation cache" in str(w.message)]
    _assert_coals_verdicts(robot, q, result)
