"""The notebooks are stored executed, outputs and figures included, so that they read without running.
The suite executes them again (tiny size) and compares their structure with the stored copies: the same
cells in the same order, with the same types, sources and tags, and each code cell's outputs of the same
kinds (a stdout stream, a PNG, a Markdown table, ...) and no error; not the numbers and not the pixels.

After editing a notebook, store it executed again (default size, from the repo root):

    python tests/test_notebooks.py [NAME.ipynb ...]
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbformat import NotebookNode

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
NAMES = ["01_quickstart.ipynb", "02_train_curriculum.ipynb", "03_evaluate_and_selfplay.ipynb"]
IMAGES = {"image/png", "image/gif"}


def execute(book: NotebookNode, cwd: Path, kernel: str = "python3") -> NotebookNode:
    """A copy of `book` executed top to bottom in a new kernel started in `cwd` (figures go to
    `cwd`/notebook_outputs); the outputs of the stored copy are dropped first. An error is kept as the
    cell's output (the later cells still run), for the caller to report."""
    book = copy.deepcopy(book)
    for cell in book.cells:
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
            cell.metadata.pop("execution", None)
    cwd.mkdir(parents=True, exist_ok=True)
    NotebookClient(book, timeout=900, kernel_name=kernel, record_timing=False, allow_errors=True,
                   resources={"metadata": {"path": str(cwd)}}).execute()
    return book


def output_kind(output: NotebookNode) -> str:
    """What an output is, not what it says: "stream:stdout", "display_data:image/png+text/plain", "error"."""
    if output.output_type == "stream":
        return f"stream:{output.name}"
    if output.output_type in ("display_data", "execute_result"):
        return f"{output.output_type}:{'+'.join(sorted(output.data))}"
    return output.output_type


def output_kinds(cell: NotebookNode) -> list[str]:
    """The kinds of a code cell's outputs in order; consecutive pieces of one stream count once (how a
    print is cut into messages depends on timing)."""
    kinds = [output_kind(o) for o in cell.outputs]
    return [k for i, k in enumerate(kinds) if not (k.startswith("stream:") and i and kinds[i - 1] == k)]


def structure(book: NotebookNode) -> list[dict]:
    return [{"type": c.cell_type, "source": c.source, "tags": list(c.metadata.get("tags", [])),
             **({"outputs": output_kinds(c)} if c.cell_type == "code" else {})} for c in book.cells]


def differences(stored: NotebookNode, fresh: NotebookNode) -> list[str]:
    """Where `fresh`'s structure differs from `stored`'s, one line each (empty: the same)."""
    a, b = structure(stored), structure(fresh)
    out = [] if len(a) == len(b) else [f"{len(a)} cells stored, {len(b)} now"]
    for i, (s, f) in enumerate(zip(a, b, strict=False)):
        for key in s.keys() | f.keys():
            if s.get(key) != f.get(key):
                shown = (lambda v: v) if key != "source" else (lambda v: (v or "").splitlines()[:1])
                out.append(f"cell {i} {key}: stored {shown(s.get(key))!r}, now {shown(f.get(key))!r}")
    return out


def store(names: list[str]) -> None:
    """Execute the notebooks at the default size, one after the other (so that a timing printed in one
    is not shared with another's compiles), each in a scratch folder, and store them with their outputs."""
    import tempfile

    os.environ.pop("JAXPURSUIT_NOTEBOOK_SIZE", None)
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            book = execute(nbformat.read(NOTEBOOKS / name, as_version=4), Path(tmp) / Path(name).stem)
            errors = [o for c in book.cells for o in c.get("outputs", []) if o.output_type == "error"]
            if errors:
                raise SystemExit(f"{name}: {errors[0].ename}: {errors[0].evalue}")
            nbformat.write(book, NOTEBOOKS / name)
            print(f"stored {name}", file=sys.stderr)


def stored(name: str) -> NotebookNode:
    return nbformat.read(NOTEBOOKS / name, as_version=4)


# -- the stored copies --


def test_the_notebooks_are_stored_executed_with_their_figures():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == NAMES
    for name in NAMES:
        book = stored(name)
        nbformat.validate(book)
        code = [c for c in book.cells if c.cell_type == "code"]
        assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), f"{name}: not executed in order"
        assert any("parameters" in c.metadata.get("tags", []) for c in code), f"{name}: no parameters cell"
        outputs = [o for c in code for o in c.outputs]
        assert not [o for o in outputs if o.output_type == "error"], f"{name}: stored with an error"
        assert [o for o in outputs if IMAGES & set(o.get("data", {}))], f"{name}: no figure stored"
        text = json.dumps([o for o in outputs if o.output_type == "stream"] + [o.get("data", {}).get("text/plain")
                                                                              for o in outputs])
        assert "size: small" in text, f"{name}: stored at another size than the default"
        for local in {str(ROOT), str(Path.home()), "/tmp/"}:  # a reader's view, not this machine's paths
            assert local not in text, f"{name}: an output names {local}"


# -- the structure comparison itself: it sees a changed structure and ignores changed values --


def test_the_structure_comparison_fails_on_a_changed_structure_and_ignores_numbers_and_pixels():
    book = stored("03_evaluate_and_selfplay.ipynb")
    assert differences(book, copy.deepcopy(book)) == []
    code = [i for i, c in enumerate(book.cells) if c.cell_type == "code"]
    pictured = next(i for i in code if any(IMAGES & set(o.get("data", {})) for o in book.cells[i].outputs))

    def mutated(change) -> list[str]:
        other = copy.deepcopy(book)
        change(other)
        return differences(book, other)

    assert mutated(lambda b: b.cells.pop(code[-1]))  # a cell removed
    assert mutated(lambda b: b.cells.insert(1, nbformat.v4.new_markdown_cell("more")))  # one added
    assert mutated(lambda b: b.cells.insert(0, b.cells.pop(1)))  # two swapped
    assert mutated(lambda b: b.cells[code[0]].update(source=b.cells[code[0]].source + "\nx = 1"))  # edited
    assert mutated(lambda b: b.cells[code[1]].metadata.update(tags=[]))  # no parameters cell any more
    assert mutated(lambda b: b.cells[pictured].outputs.pop())  # a figure gone
    assert mutated(lambda b: b.cells[pictured].outputs.__setitem__(  # a figure that became text
        -1, nbformat.v4.new_output("stream", name="stdout", text="no figure")))
    assert mutated(lambda b: b.cells[pictured].outputs[-1].data.pop("image/png"))
    assert mutated(lambda b: b.cells[code[-1]].outputs.append(
        nbformat.v4.new_output("error", ename="ValueError", evalue="bad", traceback=[])))
    assert mutated(lambda b: b.cells[code[-1]].outputs.append(
        nbformat.v4.new_output("stream", name="stderr", text="a warning")))

    def new_values(b):  # other numbers and other pixels, the same structure
        for c in b.cells:
            for o in c.get("outputs", []):
                if o.output_type == "stream":
                    o.text = o.text.replace("1", "2")
                for mime in o.get("data", {}):
                    o.data[mime] = "AAAA" if mime.startswith("image/") else "other"

    assert mutated(new_values) == []

    def split_print(b):  # a print that arrives as two messages is still one stream
        c = next(c for c in b.cells if c.get("outputs") and c.outputs[0].output_type == "stream")
        c.outputs.insert(1, nbformat.v4.new_output("stream", name=c.outputs[0].name, text="more\n"))

    assert mutated(split_print) == []


# -- executed again --


def test_the_notebooks_execute_again_with_the_stored_structure(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXPURSUIT_NOTEBOOK_SIZE", "tiny")  # the kernels inherit it
    books = {name: stored(name) for name in NAMES}
    # The kernels are separate processes: running them side by side overlaps their start-up and compiles.
    with ThreadPoolExecutor(len(NAMES)) as pool:
        fresh = dict(zip(NAMES, pool.map(lambda n: execute(books[n], tmp_path / Path(n).stem), NAMES), strict=True))
    problems = {}  # every notebook's, not only the first one's
    for name in NAMES:
        errors = [o for c in fresh[name].cells for o in c.get("outputs", []) if o.output_type == "error"]
        problems[name] = [f"{e.ename}: {e.evalue}" for e in errors] + differences(books[name], fresh[name])
        if not list((tmp_path / Path(name).stem / "notebook_outputs").rglob("*.png")):
            problems[name].append("no PNG written to notebook_outputs/")
    assert not {k: v for k, v in problems.items() if v}, "executed again, the notebooks differ from the stored " \
        f"copies (store them again: python tests/test_notebooks.py): {problems}"


# -- the install cell, in a fresh kernel of a venv without jaxpursuit --


def test_the_install_cell_makes_jaxpursuit_importable_in_the_running_kernel(tmp_path, monkeypatch):
    """Today's site-packages holds jaxpursuit's dependencies but not jaxpursuit; a new venv sees those
    through a .pth file (a folder of links to everything but jaxpursuit's own entries), so pip finds them
    installed and builds only jaxpursuit. The first cell of a stored notebook runs in a kernel of that
    venv started before the install; the next cell imports jaxpursuit in the same kernel."""
    clone = tmp_path / "clone"
    clone.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        if (ROOT / name).exists():
            shutil.copy(ROOT / name, clone / name)
    shutil.copytree(ROOT / "jaxpursuit", clone / "jaxpursuit", ignore=shutil.ignore_patterns("__pycache__"))
    (clone / "notebooks").mkdir()

    ours = Path(sysconfig.get_path("purelib"))
    deps = tmp_path / "deps"
    deps.mkdir()
    for entry in ours.iterdir():
        if "jaxpursuit" not in entry.name and entry.suffix != ".pth":
            (deps / entry.name).symlink_to(entry)
    fresh = tmp_path / "venv"
    venv.create(fresh, with_pip=False)  # pip itself comes with the dependencies
    python = fresh / "bin" / "python"
    purelib = Path(subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                                  check=True, capture_output=True, text=True).stdout.strip())
    (purelib / "dependencies.pth").write_text(f"{deps}\n")
    probe = "import importlib.util, jax, ipykernel; print(importlib.util.find_spec('jaxpursuit'))"
    assert subprocess.run([python, "-c", probe], cwd=tmp_path, check=True, capture_output=True,
                          text=True).stdout.strip() == "None", "the fresh venv must lack jaxpursuit"

    kernels = tmp_path / "jupyter" / "kernels" / "fresh"
    kernels.mkdir(parents=True)
    (kernels / "kernel.json").write_text(json.dumps(
        {"argv": [str(python), "-m", "ipykernel_launcher", "-f", "{connection_file}"],
         "display_name": "fresh venv", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("PIP_NO_INPUT", "1")
    install = stored(NAMES[0]).cells[1]
    assert install.source.startswith("# Set-up: install jaxpursuit"), "the install cell is the first code cell"
    book = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(install.source), nbformat.v4.new_code_cell(
        "import jaxpursuit, jaxpursuit.env\nprint(jaxpursuit.__file__)")])
    book = execute(book, clone / "notebooks", kernel="fresh")
    errors = [o for c in book.cells for o in c.outputs if o.output_type == "error"]
    assert not errors, f"{errors[0].ename}: {errors[0].evalue}" if errors else ""
    printed = "".join(o.text for o in book.cells[1].outputs if o.output_type == "stream")
    assert Path(printed.strip()) == clone / "jaxpursuit" / "__init__.py", printed
    assert list(purelib.glob("__editable__*jaxpursuit*.pth")), "pip installed it into the fresh venv"


if __name__ == "__main__":
    store(sys.argv[1:] or NAMES)
