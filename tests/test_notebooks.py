"""The notebooks run top to bottom on reduced sizes (DLGJK_NOTEBOOK_SMALL=1) and
write their figure; they are committed without outputs."""

import importlib.util
import json
import pathlib

import pytest

pytestmark = pytest.mark.slow  # minutes of compilation or training

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))
FIGURES = {
    "01_robot": "nb01_robot.png",
    "02_workspace": "nb02_workspace.png",
    "03_dlnet": "nb03_dlnet.png",
    "04_paths": "nb04_paths.png",
    "05_planning": "nb05_planning.png",
    "06_trajopt": "nb06_trajopt.png",
}


def test_notebooks_without_outputs():
    assert [nb.stem for nb in NOTEBOOKS] == sorted(FIGURES)
    for nb in NOTEBOOKS:
        cells = json.loads(nb.read_text())["cells"]
        code = [c for c in cells if c["cell_type"] == "code"]
        assert code and all(not c["outputs"] and c["execution_count"] is None for c in code), nb


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path, monkeypatch):
    if importlib.util.find_spec("nbclient") is None:
        pytest.skip("nbclient is not installed (it is in the 'test' extra)")
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("DLGJK_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("DLGJK_FIG_DIR", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    figure = tmp_path / FIGURES[path.stem]
    assert figure.exists() and figure.stat().st_size > 10_000
