"""The notebooks run top to bottom (tiny size, as CI runs them), and are stored without outputs."""

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def execute(path: Path, cwd: Path):
    book = nbformat.read(path, as_version=4)
    code = [c for c in book.cells if c.cell_type == "code"]
    assert all(not c.outputs and c.execution_count is None for c in code), f"{path.name}: outputs stored in git"
    assert any("parameters" in c.metadata.get("tags", []) for c in code), f"{path.name}: no parameters cell"
    cwd.mkdir()
    NotebookClient(book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}).execute()
    return [c for c in book.cells if c.cell_type == "code"]


def test_the_three_notebooks_run_top_to_bottom(tmp_path, monkeypatch):
    assert [p.name for p in NOTEBOOKS] == ["01_quickstart.ipynb", "02_train_curriculum.ipynb",
                                           "03_evaluate_and_selfplay.ipynb"]
    monkeypatch.setenv("JAXPURSUIT_NOTEBOOK_SIZE", "tiny")
    assert os.environ["JAXPURSUIT_NOTEBOOK_SIZE"] == "tiny"  # the kernels inherit it
    # The kernels are separate processes: running them side by side overlaps their start-up and compiles.
    with ThreadPoolExecutor(len(NOTEBOOKS)) as pool:
        runs = list(pool.map(lambda p: (p, execute(p, tmp_path / p.stem)), NOTEBOOKS))
    for path, code in runs:
        outputs = [o for c in code for o in c.outputs]
        assert not [o for o in outputs if o.output_type == "error"], path.name
        assert [o for o in outputs if {"image/png", "image/gif"} & set(o.get("data", {}))], \
            f"{path.name} shows no picture"
        assert list((tmp_path / path.stem / "notebook_outputs").rglob("*.png")), path.name
