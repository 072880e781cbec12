"""The snippets of the README, docs/urdf.md and docs/mjcf.md run as written, in order, one
namespace per file (as a reader pastes them into one session)."""

import importlib.metadata
import pathlib
import re

import pytest

pytestmark = pytest.mark.slow

ROOT = pathlib.Path(__file__).parent.parent


def python_blocks(path: pathlib.Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/urdf.md", "docs/mjcf.md"])
def test_snippets_run_as_written(doc, tmp_path, monkeypatch):
    blocks = python_blocks(ROOT / doc)
    assert blocks, f"{doc} has no python snippets"
    urdf = [("load_robot(urdf" in b or "example" in b) for b in blocks]
    if any(urdf):
        try:
            importlib.metadata.distribution("example-robot-data")
        except importlib.metadata.PackageNotFoundError:
            pytest.skip("URDF snippets need the 'robots' extra (example-robot-data)")
    monkeypatch.chdir(tmp_path)  # files the snippets write (plan.yaml) go there
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, doc, "exec"), namespace)  # noqa: S102
