"""The notebooks run top to bottom (tiny size, as CI runs them), and are stored without outputs."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def test_the_three_notebooks_are_there():
    assert [p.name for p in NOTEBOOKS] == ["01_quickstart.ipynb", "02_train_curriculum.ipynb",
                                           "03_evaluate_and_selfplay.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_top_to_bottom(path, tmp_path, monkeypatch):
    book = nbformat.read(path, as_version=4)
    code = [c for c in book.cells if c.cell_type == "code"]
    assert all(not c.outputs and c.execution_count is None for c in code), "outputs must be stripped in git"
    assert any("parameters" in c.metadata.get("tags", []) for c in code)
    monkeypatch.setenv("JAXPURSUIT_NOTEBOOK_SIZE", "tiny")
    NotebookClient(book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors
    images = [o for c in code for o in c.outputs if {"image/png", "image/gif"} & set(o.get("data", {}))]
    assert images, "every notebook shows at least one picture"
    assert list((tmp_path / "notebook_outputs").rglob("*.png"))
