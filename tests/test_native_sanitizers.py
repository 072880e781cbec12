"""The native kernel under AddressSanitizer and UBSan: its tests of robot pairs,
degenerate and non-finite hulls, malformed inputs and threads run on a build with
both sanitizers (`tools/sanitize_native.py`), and no sanitizer reports."""

import json
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).parent.parent
SUBSET = (
    "robot_pairs or degenerate or non_finite or malformed or thread_count or check_mode"
    " or pose_ind or pair_bounds or bad_input or groups_not_checked or bad_buffers"
)


@pytest.mark.slow
def test_native_kernel_tests_pass_under_asan_and_ubsan():
    if shutil.which("g++") is None:
        pytest.skip("needs g++ (the native kernel's compiler)")
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "sanitize_native.py"), "-k", SUBSET, "--json"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["exit_code"] == 0 and not summary["sanitizer_reports"], out.stdout[-5000:]
    assert " passed" in summary["pytest_tail"] and "failed" not in summary["pytest_tail"]
