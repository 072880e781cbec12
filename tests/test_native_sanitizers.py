"""The native kernels under AddressSanitizer and UBSan: their tests marked `sanitize`
(robot pairs, degenerate and non-finite hulls, malformed and out-of-range inputs,
threads, nested vmap, the guard's direct call, forward kinematics) run on a build with
both sanitizers (`tools/sanitize_native.py`), and no sanitizer reports."""

import json
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).parent.parent


@pytest.mark.slow
def test_native_kernel_tests_pass_under_asan_and_ubsan():
    if shutil.which("g++") is None:
        pytest.skip("needs g++ (the native kernel's compiler)")
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "sanitize_native.py"), "--json"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["exit_code"] == 0 and not summary["sanitizer_reports"], out.stdout[-5000:]
    assert " passed" in summary["pytest_tail"] and "failed" not in summary["pytest_tail"]
