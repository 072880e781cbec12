"""Strict numerics for every test, and shared fixtures."""

import os
import subprocess
import sys
import tempfile

# The suite's workers (pytest -n 2) share the machine's cores: each runs BLAS on one
# thread, so NumPy's float64 passes do not oversubscribe them (BLAS reads its variable
# when numpy is first imported, below; a plugin that imported it earlier only loses the
# speed-up). XLA keeps its threads: the native kernel's custom calls and the sanitizer
# run measured slower on one.
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

FAST_COMPILE = "--xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=1"
"""The XLA flags the suite compiles with: XLA:CPU's loop emitters in place of its
fusion emitters, and LLVM's lighter optimisation. Compilation is half of the suite's
time, and these take less of it (`tools/compile_times.py`, run under each: the first
pure-JAX `exact_check` of four_arm 3.1 s in place of 4.3 s, `signed_distances` 4.7 s
in place of 6.8 s). The loop emitters alone spend seconds unrolling some small
reductions (`jnp.sum` of a (4, 32, 27) array: 4.7 s); the lighter optimisation stops
that. The compiled kernels run about 1.6x slower (46 ms in place of 29 ms a call),
which costs the suite little. tests/test_xla_defaults.py runs the pure-JAX kernels'
comparisons with coal again under XLA's defaults, as users run them."""


def _compile_fast() -> None:
    """Adds `FAST_COMPILE` to XLA_FLAGS, for this process and the ones it starts (pytest
    workers, notebook kernels, `dlgjk` subprocesses), once a child has shown that this
    jaxlib knows the flags (XLA aborts on one it does not know). The user's own flags are
    kept in DLGJK_TEST_USER_XLA_FLAGS; DLGJK_TEST_XLA_DEFAULTS=1 leaves XLA_FLAGS alone."""
    flags = os.environ.get("XLA_FLAGS", "")
    os.environ.setdefault("DLGJK_TEST_USER_XLA_FLAGS", flags)
    if os.environ.get("DLGJK_TEST_XLA_DEFAULTS") == "1" or "DLGJK_TEST_XLA_PROBED" in os.environ:
        return
    os.environ["DLGJK_TEST_XLA_PROBED"] = "1"
    fast = f"{flags} {FAST_COMPILE}".strip()
    probe = subprocess.run(
        [sys.executable, "-c", "import jax.numpy as jnp; jnp.zeros(1).block_until_ready()"],
        env=dict(os.environ, XLA_FLAGS=fast),
        capture_output=True,
    )
    if probe.returncode == 0:
        os.environ["XLA_FLAGS"] = fast


_compile_fast()

import jax  # noqa: E402  (after XLA_FLAGS is set)
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_enable_x64", True)  # float64 available; tests pick dtypes explicitly

import dlgjk_jax  # noqa: E402
from dlgjk_jax._src import compilation_cache  # noqa: E402

# One persistent compilation cache per test session, fresh (so every kernel is still
# compiled once per run), shared with the `dlgjk` subprocesses the tests start.
if not os.environ.get("DLGJK_CACHE_DIR"):
    os.environ["DLGJK_CACHE_DIR"] = tempfile.mkdtemp(prefix="dlgjk-test-xla-")
os.environ.setdefault("DLGJK_CACHE_MIN_COMPILE_SECONDS", "0.2")
"""Only programs that took 0.2 s or more to compile are written to the suite's cache
(the package writes every one). JAX's size-limited cache reads every entry's timestamp
on each write. Most compiles take under 0.2 s (eager operations, small helpers); a
process that needs one again compiles it. Two whole runs back to back
(`tools/profile_suite.py`): with DLGJK_CACHE_MIN_COMPILE_SECONDS=0, 990 writes in 85.2
s and 1,377 s of worker time; then with 0.2, 302 writes in 13.9 s and 1,267 s."""
dlgjk_jax.enable_compilation_cache()

from .robot_files import CHUNK, TWO_ARMS, coarse_toml  # noqa: E402


@pytest.fixture(scope="session")
def robot():
    return dlgjk_jax.load_robot("four_arm")


@pytest.fixture(scope="session")
def coarse(tmp_path_factory):
    """four_arm on a coarse motor grid (11 x 19 x 19 DL-Train states)."""
    path = tmp_path_factory.mktemp("robot") / "coarse.toml"
    path.write_text(coarse_toml())
    return dlgjk_jax.load_robot(path)


@pytest.fixture(scope="session")
def coarse_data(coarse, tmp_path_factory):
    """The coarse robot's LF-RF DL-Train dataset, built once (an uninterrupted run)."""
    from dlgjk_jax._src.learning import dataset

    out = tmp_path_factory.mktemp("data")
    path = dataset.build_dataset(
        coarse, "LF-RF", out, chunk_size=CHUNK, check_samples=0, progress=False
    )
    return dataset.load_dataset(path, coarse)


@pytest.fixture(scope="session")
def twin(tmp_path_factory):
    """Path of the two-arm test URDF (`robot_files.TWO_ARMS`)."""
    path = tmp_path_factory.mktemp("twin") / "twin.urdf"
    path.write_text(TWO_ARMS)
    return path


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(params=["native", "jax"])
def kernel(request, monkeypatch):
    """Runs a test once on each GJK kernel: the native CPU lowering and the pure-JAX
    kernel (`DLGJK_NATIVE=0`), on the same states, against the same judge."""
    from dlgjk_jax._src.checking.backend import kernel_backend
    from dlgjk_jax._src.geometry.native_library import native_unavailable_reason

    if request.param == "native":
        reason = native_unavailable_reason()
        if reason:
            pytest.skip(reason)
        monkeypatch.setenv("DLGJK_NATIVE", "1")
    else:
        monkeypatch.setenv("DLGJK_NATIVE", "0")
    assert kernel_backend() == request.param
    return request.param


LONGEST_FIRST = (
    "test_native_gjk.py",
    "test_grouped_check.py",
    "test_example_robots.py",
    "test_cli.py",
    "test_state_check.py",
    "test_posed_signed.py",
    "test_dlnet_rounding.py",
    "test_kinematics.py",
    "test_pinocchio_robots.py",
    "test_native_sanitizers.py",
    "test_gjk.py",
    "test_decompose.py",
    "test_crash_safety.py",
    "test_signed_distance.py",
    "test_fuzz.py",
    "test_scenes.py",
    "test_types.py",
    "test_mjcf.py",
    "test_verdicts.py",
    "test_notebooks.py::test_notebook_runs[06_trajopt]",
    "test_dataset.py",
    "test_distributed.py",
    "test_trajopt.py",
    "test_piece_cache.py",
    "test_exact_check.py",
    "test_xla_defaults.py",
    "test_view.py",
    "test_notebooks.py::test_notebook_runs[05_planning]",
    "test_repair.py",
)
"""The order the units of work (`ModuleScheduling`) start in: the longest first
(measured by `tools/profile_suite.py`: 11 to 62 s each, of 867 s in all; mypy's
cold run, 18-35 s in a fresh clone, is warm in a checkout that ran it before; a unit
missing here only starts later), so the last units to finish are short ones and
neither worker waits long for the other at the end. The sanitized run starts after the
six modules whose `sanitize` tests it repeats: it then finds their kernels in the
test run's compilation cache, as those tests write every program they compile
(`_sanitize_tests_cache_every_program`; `tools/sanitize_native.py --json`: 26.5 s of
tests on a cold cache, 14.6 s after those tests ran with the same DLGJK_CACHE_DIR)."""


@pytest.fixture(autouse=True)
def _sanitize_tests_cache_every_program(request):
    """A test marked `sanitize` writes every program it compiles to the cache, also those
    under `DLGJK_CACHE_MIN_COMPILE_SECONDS` (the native kernels' programs compile in a
    fraction of that): the sanitized run repeats it and loads them."""
    if request.node.get_closest_marker("sanitize") is None:
        yield
        return
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    try:
        yield
    finally:
        jax.config.update(
            "jax_persistent_cache_min_compile_time_secs", compilation_cache.min_compile_seconds()
        )


def _rank(item) -> tuple[int, bool]:
    """Sort key of a test: its unit's place in `LONGEST_FIRST` (the rest after, in
    collection order), then the tests marked `slow` first within it."""
    nodeid = item.nodeid.removeprefix("tests/")
    rank = next((i for i, unit in enumerate(LONGEST_FIRST) if nodeid.startswith(unit)), None)
    return (len(LONGEST_FIRST) if rank is None else rank), item.get_closest_marker("slow") is None


def pytest_collection_modifyitems(config, items):
    """The longest units of work first (`LONGEST_FIRST`), then the tests marked `slow`,
    so that with pytest-xdist they start early instead of running alone at the end."""
    items.sort(key=_rank)


try:
    from xdist.scheduler import LoadScopeScheduling
except ImportError:  # pytest-xdist is in the `test` extra; without it the suite runs serially
    LoadScopeScheduling = None

if LoadScopeScheduling is not None:

    class ModuleScheduling(LoadScopeScheduling):
        """`pytest -n N` hands each worker whole test modules, in collection order (the
        longest first: `pytest_collection_modifyitems`): a module's tests share kernels
        compiled for the same robots and shapes, which two workers would each compile
        again (`tools/profile_suite.py`: the suite's worker time 2,547 s with `--dist
        load`, 1,895 s by module). A notebook test starts a kernel process of its own and
        shares nothing, so each is a unit of its own."""

        def _split_scope(self, nodeid):
            module = nodeid.split("::", 1)[0]
            return nodeid if module.endswith("test_notebooks.py") else module

    @pytest.hookimpl(optionalhook=True)  # `-p no:xdist` (tools/sanitize_native.py) lacks it
    def pytest_xdist_make_scheduler(config, log):
        explicit = any(arg.startswith("--dist") for arg in config.invocation_params.args)
        if config.getoption("dist") == "load" and not explicit:  # -n's default, not asked for
            return ModuleScheduling(config, log)
        return None
