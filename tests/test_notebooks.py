"""The notebooks: each `notebooks/NN_name.py` (jupytext percent format, the source of truth)
matches its paired, output-free `.ipynb`, and executes from top to bottom without an error,
a warning or anything on stderr, with every figure rendering.

Execution runs an in-memory copy of the `.py` notebook in a fresh kernel of this very
interpreter (a kernelspec written for the test points at `sys.executable`), in a temporary
working directory, with matplotlib's inline backend (each figure rendered to a PNG output, as
in Jupyter); nothing is written back to the repository. With `BGJAX_EXECUTED_NOTEBOOKS` set
to a folder (`make test` and `make docs` set it to `build/notebooks`), each notebook that
passes is also saved there with its outputs and its source's digest: the documentation site
renders those copies (`docs/hooks/bgjax_docs.py` checks the digest), so a notebook runs once
per suite.
"""

import hashlib
import json
import os
import sys
from pathlib import Path

import pytest

jupytext = pytest.importorskip("jupytext", reason="the notebook tests need jupytext (dev extra)")
nbclient = pytest.importorskip("nbclient", reason="the notebook tests need nbclient (dev extra)")
nbformat = pytest.importorskip("nbformat", reason="the notebook tests need nbformat (dev extra)")
pytest.importorskip("ipykernel", reason="the notebook tests need ipykernel (dev extra)")
from jupyter_client.kernelspec import KernelSpecManager  # noqa: E402 (after the skips)
from jupyter_client.manager import AsyncKernelManager  # noqa: E402

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("[0-9][0-9]_*.py"))
KERNEL_NAME = "bgjax-notebook-tests"
#: Where passing notebooks are saved with their outputs, if set (relative: to the repository).
EXECUTED_ENV = "BGJAX_EXECUTED_NOTEBOOKS"
#: Figures render into the notebook as PNG outputs, as in Jupyter, and so on the site.
BACKEND = "module://matplotlib_inline.backend_inline"
#: Seconds any one cell may take (compiles dominate; generous for a busy 2-core machine).
CELL_TIMEOUT = 300

# Run first in the kernel: it must be this interpreter, and warnings are errors, as in the
# test suite (pyproject's filterwarnings = error).
PROLOGUE = f"""\
import sys, warnings
assert sys.prefix == {sys.prefix!r}, f"kernel runs {{sys.executable}}, not {sys.executable!r}"
warnings.simplefilter("error")
"""
# Run last: the inline backend renders a cell's figures when the cell ends; a figure still
# open here was never shown, and would be missing from the page.
EPILOGUE = """\
import matplotlib.pyplot as plt
print(f"figures left open: {len(plt.get_fignums())}")
"""


def test_there_are_notebooks():
    names = [p.stem for p in NOTEBOOKS]
    assert len(names) >= 4, f"expected at least four notebooks in {NOTEBOOK_DIR}, found {names}"


def _cells(notebook):
    return [(cell.cell_type, cell.source) for cell in notebook.cells]


@pytest.mark.parametrize("source", NOTEBOOKS, ids=lambda p: p.stem)
def test_paired_notebook_in_sync_and_without_outputs(source):
    paired = source.with_suffix(".ipynb")
    assert paired.exists(), f"{paired.name} is missing: run `jupytext --sync {source.name}`"
    from_py = jupytext.read(source)
    from_ipynb = jupytext.read(paired)
    assert from_py.metadata["jupytext"]["formats"] == "ipynb,py:percent"
    assert from_ipynb.metadata["jupytext"]["formats"] == "ipynb,py:percent"
    assert _cells(from_py) == _cells(from_ipynb), (
        f"{source.name} and {paired.name} differ: run `jupytext --sync {source.name}`"
    )
    # The repository's .ipynb carries no outputs (diffs stay readable; results are made here).
    raw = nbformat.read(paired, as_version=4)
    for i, cell in enumerate(raw.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, (
                f"{paired.name}, cell {i}: outputs are stored; strip them "
                f"(`jupytext --to ipynb {source.name}`)"
            )
    first = from_py.cells[0]
    assert first.cell_type == "markdown" and first.source.startswith("# "), (
        f"{source.name} must open with a markdown cell whose title says what it shows"
    )
    assert 'jax.config.update("jax_enable_x64", True)' in source.read_text(), (
        f"{source.name} must enable float64 itself"
    )


@pytest.fixture(scope="module")
def kernel_specs(tmp_path_factory):
    """A kernelspec for this interpreter, in a directory of its own (so no user or system
    kernel of the same name can shadow it)."""
    kernels = tmp_path_factory.mktemp("kernels")
    (kernels / KERNEL_NAME).mkdir()
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "bgjax notebook tests",
        "language": "python",
    }
    (kernels / KERNEL_NAME / "kernel.json").write_text(json.dumps(spec))
    return KernelSpecManager(kernel_dirs=[str(kernels)])


@pytest.mark.parametrize("source", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(source, kernel_specs, tmp_path):
    notebook = jupytext.read(source)  # in memory: the repository's files are not touched
    notebook.cells.insert(0, nbformat.v4.new_code_cell(PROLOGUE))
    notebook.cells.append(nbformat.v4.new_code_cell(EPILOGUE))
    manager = AsyncKernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=kernel_specs)
    client = nbclient.NotebookClient(
        notebook,
        km=manager,
        timeout=CELL_TIMEOUT,
        startup_timeout=120,
        allow_errors=False,
        shutdown_kernel="immediate",
        resources={"metadata": {"path": str(tmp_path)}},  # the kernel's working directory
    )
    env = dict(os.environ, MPLBACKEND=BACKEND, JAX_NUMPY_RANK_PROMOTION="raise",
               JAX_PLATFORMS="cpu")  # fmt: skip
    env.pop("JAX_ENABLE_X64", None)  # the notebook must switch float64 on itself
    before = {p.name: p.stat().st_mtime_ns for p in NOTEBOOK_DIR.iterdir()}
    # Raises CellExecutionError, with the traceback, on any error. `cleanup_kc`: shut the
    # kernel down and close its channels afterwards, also on failure (the client would leave
    # a kernel manager it did not create running).
    client.execute(env=env, cleanup_kc=True)
    after = {p.name: p.stat().st_mtime_ns for p in NOTEBOOK_DIR.iterdir()}
    assert after == before, f"executing {source.name} changed files in {NOTEBOOK_DIR.name}/"

    stderr = [
        (i, output["text"])
        for i, cell in enumerate(notebook.cells)
        if cell.cell_type == "code"
        for output in cell.outputs
        if output.get("output_type") == "stream" and output.get("name") == "stderr"
    ]
    assert not stderr, f"{source.name} wrote to stderr: {stderr}"
    # A figure that fails to render is a traceback in the cell's outputs, not a failed cell.
    errors = [
        (i, output.get("ename"))
        for i, cell in enumerate(notebook.cells)
        if cell.cell_type == "code"
        for output in cell.outputs
        if output.get("output_type") == "error"
    ]
    assert not errors, f"{source.name} shows errors: {errors}"
    printed = "".join(output.get("text", "") for output in notebook.cells[-1].outputs)
    assert int(printed.rsplit("figures left open:", 1)[1]) == 0, (
        f"{source.name} leaves figures open that it never shows (plt.show() draws them)"
    )
    n_figures = sum(
        "image/png" in output.get("data", {})
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.outputs
    )
    assert n_figures >= 2, f"{source.name} shows {n_figures} figure(s); a notebook shows plots"

    folder = os.environ.get(EXECUTED_ENV)
    if folder:
        _save_executed(notebook, source, Path(folder))


def _save_executed(notebook, source, folder):
    """The executed notebook as a reader sees it (without the test's first and last cells),
    with the digest of the source it was executed from."""
    if not folder.is_absolute():
        folder = NOTEBOOK_DIR.parent / folder
    folder.mkdir(parents=True, exist_ok=True)
    notebook.cells = notebook.cells[1:-1]
    for cell in notebook.cells:  # numbered as if run without the test's first cell
        if cell.cell_type == "code" and cell.execution_count is not None:
            cell.execution_count -= 1
            for output in cell.outputs:
                if output.get("execution_count") is not None:
                    output["execution_count"] -= 1
    digest = hashlib.sha256(source.read_bytes()).hexdigest()
    notebook.metadata["bgjax"] = {"source_sha256": digest}
    target = folder / f"{source.stem}.ipynb"
    partial = target.with_name(f".{target.name}.partial")
    nbformat.write(notebook, partial)
    partial.replace(target)  # whole or not at all
