"""The notebooks: each `notebooks/NN_name.py` (jupytext percent format, the source of truth)
matches its paired, output-free `.ipynb`, and executes from top to bottom without an error,
a warning or anything on stderr, with every figure rendering.

Execution runs an in-memory copy of the `.py` notebook in a fresh kernel of this very
interpreter (a kernelspec written for the test points at `sys.executable`), in a temporary
working directory, with `MPLBACKEND=Agg`; nothing is written back to the repository.
"""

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
#: Seconds any one cell may take (compiles dominate; generous for a busy 2-core machine).
CELL_TIMEOUT = 300

# Run first in the kernel: it must be this interpreter, and warnings are errors, as in the
# test suite (pyproject's filterwarnings = error).
PROLOGUE = f"""\
import sys, warnings
assert sys.prefix == {sys.prefix!r}, f"kernel runs {{sys.executable}}, not {sys.executable!r}"
warnings.simplefilter("error")
"""
# Run last: draw every figure the notebook left open (the Agg backend draws nothing until
# asked), so a figure that cannot render fails the test, and report how many there were.
EPILOGUE = """\
import matplotlib.pyplot as plt
numbers = plt.get_fignums()
for number in numbers:
    plt.figure(number).canvas.draw()
print(f"figures rendered: {len(numbers)}")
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
    env = dict(os.environ, MPLBACKEND="Agg", JAX_NUMPY_RANK_PROMOTION="raise",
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
    printed = "".join(output.get("text", "") for output in notebook.cells[-1].outputs)
    n_figures = int(printed.rsplit("figures rendered:", 1)[1])
    assert n_figures >= 2, f"{source.name} draws {n_figures} figure(s); a notebook shows plots"
