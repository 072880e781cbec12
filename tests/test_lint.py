"""ruff keeps the package, tests and tools clean (skipped where ruff is missing)."""

import importlib.util
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_ruff_clean():
    if importlib.util.find_spec("ruff") is None:
        pytest.skip("ruff is not installed (it is in the 'test' extra)")
    out = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "dlgjk_jax", "tests", "tools", "notebooks"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_readme_opens_with_its_title_and_the_ci_test_command():
    """The README's first line is its title, then one bash block of two set-up lines:
    `dlgjk demo`'s, then the test command CI runs (.ci/test-command, one place)."""
    lines = (ROOT / "README.md").read_text().splitlines()
    assert lines[0].startswith("# ") and lines[1] == "" and lines[2] == "```bash"
    assert lines[3].endswith("dlgjk demo") and lines[5] == "```"
    assert lines[4] == (ROOT / ".ci" / "test-command").read_text().splitlines()[0]
