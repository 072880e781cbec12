"""The API reference builds from the docstrings (tools/api_docs.py, pdoc) and documents
the public names, and only the public modules."""

import importlib.util
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_the_api_reference_builds_with_the_public_names(tmp_path):
    if importlib.util.find_spec("pdoc") is None:
        pytest.skip("pdoc is not installed (it is in the 'test' extra)")
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "api_docs.py"), "-o", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    root = (tmp_path / "dlgjk_jax.html").read_text()
    import dlgjk_jax

    missing = [n for n in dlgjk_jax.__all__ if f'id="{n}"' not in root and n != "__version__"]
    assert not missing, missing
    assert 'id="HullJudge"' in (tmp_path / "dlgjk_jax" / "judges.html").read_text()
    assert 'id="rounding_slack"' in (tmp_path / "dlgjk_jax" / "learning.html").read_text()
    pages = {p.stem for p in (tmp_path / "dlgjk_jax").glob("*.html")}
    assert pages == {"bench", "cli", "judges", "learning", "planning", "tools"}, pages
    assert 'id="SoakResult"' in (tmp_path / "dlgjk_jax" / "bench.html").read_text()
    assert 'id="main"' in (tmp_path / "dlgjk_jax" / "cli.html").read_text()
