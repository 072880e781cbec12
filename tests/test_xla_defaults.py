"""The pure-JAX kernels compiled by XLA's default CPU code generator, as users run them.

The suite compiles with `conftest.FAST_COMPILE` (XLA:CPU's loop emitters and LLVM's
lighter optimisation, for less compile time). Here a child pytest, with the user's own
XLA_FLAGS, runs the pure-JAX kernels' comparisons with coal again: GJK's float32
distances on random hulls, and `exact_check`'s pair distances and verdicts on 400
four_arm states."""

import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).parent.parent
TESTS = (
    "tests/test_gjk.py::test_gjk_batch_matches_coal_and_reports_like_gjk[float32]",
    "tests/test_exact_check.py::test_exact_check_matches_coal[jax]",
)


@pytest.mark.slow
def test_pure_jax_kernels_match_coal_under_xla_defaults():
    env = dict(os.environ, DLGJK_TEST_XLA_DEFAULTS="1")
    env["XLA_FLAGS"] = os.environ.get("DLGJK_TEST_USER_XLA_FLAGS", "")
    args = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist"]
    out = subprocess.run([*args, *TESTS], cwd=ROOT, env=env, capture_output=True, text=True)
    tail = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else out.stderr[-2000:]
    assert out.returncode == 0, out.stdout[-5000:] + out.stderr[-2000:]
    assert "2 passed" in tail, tail
