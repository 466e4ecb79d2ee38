"""MkDocs hooks of the bgjax site: what the strict build checks, and the pages it makes.

Checked (each a build error):

- every public name of `bgjax/__init__.py` has exactly one reference entry
  (`::: bgjax.NAME`) on some page, and no entry names anything else;
- every public name has a docstring (as griffe reads it, so also the constants');
- every public callable's entry renders each of its arguments in its signature;
- every notebook `notebooks/NN_name.py` has an executed copy made from its current source
  (the copies the notebook tests write, see `tests/test_notebooks.py`), without an error in
  it; the site renders those copies with their outputs.

Made: the command-line reference from the program's own `--help` texts (`cli.md`), and
MathML from the TeX of `$$ ... $$` blocks, each on lines of its own (so the site needs no
script from elsewhere to show an equation).
"""

from __future__ import annotations

import ast
import contextlib
import enum
import functools
import hashlib
import html
import inspect
import io
import json
import os
import re
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK_DIR = ROOT / "notebooks"
#: Where the notebook tests save the executed copies when this variable names a folder
#: (relative: to the repository); `make test` and `make docs` set it to the default.
EXECUTED_ENV = "BGJAX_EXECUTED_NOTEBOOKS"
DEFAULT_EXECUTED = ROOT / "build" / "notebooks"
CLI_MARKER = "<!-- the command-line reference is generated here -->"

_ENTRY = re.compile(r"^:::[ \t]+bgjax\.([A-Za-z_]\w*)[ \t]*$", re.M)


def executed_dir() -> Path:
    value = os.environ.get(EXECUTED_ENV)
    if not value:
        return DEFAULT_EXECUTED
    path = Path(value)
    return path if path.is_absolute() else ROOT / path


def source_digest(source: Path) -> str:
    return hashlib.sha256(source.read_bytes()).hexdigest()


def public_names() -> list[str]:
    tree = ast.parse((ROOT / "bgjax" / "__init__.py").read_text(encoding="utf-8"))
    names = []
    for node in ast.walk(tree):  # the re-exports sit in an `if TYPE_CHECKING:` block
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            names += [alias.asname or alias.name for alias in node.names]
    for node in tree.body:
        if isinstance(node, ast.Assign):
            names += [t.id for t in node.targets if isinstance(t, ast.Name)]
    return [n for n in names if not n.startswith("_")]


# ---------------------------------------------------------------------------------------------
# the reference: every public name once, each with a docstring


def _reference_entries(docs_dir: Path) -> dict[str, list[str]]:
    entries: dict[str, list[str]] = {}
    for page in sorted(docs_dir.rglob("*.md")):
        for name in _ENTRY.findall(page.read_text(encoding="utf-8")):
            entries.setdefault(name, []).append(page.relative_to(docs_dir).as_posix())
    return entries


def _missing_docstrings(names: list[str]) -> list[str]:
    import griffe

    package = griffe.load("bgjax", search_paths=[str(ROOT)], allow_inspection=False)
    missing = []
    for name in names:
        obj = package[name]
        target = obj.final_target if obj.is_alias else obj
        if target.docstring is None or not target.docstring.value.strip():
            missing.append(f"{name} (in {target.module.path})")
    return missing


#: What the pages' entries lack, collected over the pages and reported after the build.
_signature_problems: list[str] = []


def on_pre_build(config) -> None:
    _signature_problems.clear()
    names = public_names()
    entries = _reference_entries(Path(config["docs_dir"]))
    problems = []
    missing = [n for n in names if n not in entries]
    if missing:
        problems.append("public names without a reference entry: " + ", ".join(missing))
    unknown = sorted(set(entries) - set(names))
    if unknown:
        problems.append("reference entries of names that are not public: " + ", ".join(unknown))
    twice = {n: pages for n, pages in entries.items() if len(pages) > 1}
    if twice:
        problems.append(f"public names with more than one reference entry: {twice}")
    undocumented = _missing_docstrings(names)
    if undocumented:
        problems.append("public names without a docstring: " + ", ".join(undocumented))
    if problems:
        raise PluginError("; ".join(problems))


# ---------------------------------------------------------------------------------------------
# the notebooks: the executed copies, checked against their sources


def _executed_copy(source: Path) -> Path:
    executed = executed_dir() / f"{source.stem}.ipynb"
    how = "run `make docs` (or the notebook tests with BGJAX_EXECUTED_NOTEBOOKS set)"
    if not executed.exists():
        raise PluginError(f"{source.name} has no executed copy {executed}: {how}")
    notebook = json.loads(executed.read_text(encoding="utf-8"))
    digest = notebook.get("metadata", {}).get("bgjax", {}).get("source_sha256")
    if digest != source_digest(source):
        raise PluginError(f"{executed} was not executed from the current {source.name}: {how}")
    for i, cell in enumerate(notebook["cells"]):
        for output in cell.get("outputs", []):
            if output.get("output_type") == "error":
                raise PluginError(f"{executed}, cell {i}: an error: {output.get('ename')}")
    return executed


def on_files(files, config):
    from mkdocs_jupyter.plugin import NotebookFile

    for source in sorted(NOTEBOOK_DIR.glob("[0-9][0-9]_*.py")):
        executed = _executed_copy(source)
        file = File.generated(config, f"notebooks/{source.stem}.ipynb", abs_src_path=str(executed))
        page = NotebookFile(file, **config)
        page.abs_src_path = str(executed)  # the wrapper would compute it from `src_dir` alone
        files.append(page)
    return files


# ---------------------------------------------------------------------------------------------
# the command-line reference and the equations


def _help(argv: list[str]) -> str:
    from bgjax.cli import main

    out = io.StringIO()
    columns = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "80"  # as wide as the page's code blocks
    try:
        with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
            main(argv)
    finally:
        if columns is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = columns
    text = out.getvalue().strip()
    if not text.startswith("usage:"):
        raise PluginError(f"`bgjax {' '.join(argv)}` printed no help: {text[:200]!r}")
    return text


def cli_reference() -> str:
    top = _help(["--help"])
    match = re.search(r"\{([\w,-]+)\}", top)
    if match is None:
        raise PluginError("`bgjax --help` lists no subcommands")
    parts = ["## bgjax", "", "```text", top, "```", ""]
    for command in match.group(1).split(","):
        parts += [f"## bgjax {command}", "", "```text", _help([command, "--help"]), "```", ""]
    return "\n".join(parts)


_BLOCK_MATH = re.compile(r"^\$\$\n(.*?)\n\$\$$", re.M | re.S)


def _mathml(tex: str, display: str) -> str:
    import latex2mathml.converter

    try:
        return latex2mathml.converter.convert(tex.strip(), display=display)
    except Exception as error:
        raise PluginError(f"cannot convert the TeX {tex!r}: {error}") from error


def on_page_markdown(markdown: str, page, config, files) -> str:
    if page.file.src_uri == "cli.md":
        if CLI_MARKER not in markdown:
            raise PluginError(f"cli.md lost its marker {CLI_MARKER!r}")
        markdown = markdown.replace(CLI_MARKER, cli_reference())
    return _BLOCK_MATH.sub(
        lambda m: f'<div class="math">{_mathml(m.group(1), "block")}</div>', markdown
    )


# ---------------------------------------------------------------------------------------------
# every callable's entry renders its arguments


@functools.cache
def _callables() -> dict[str, list[str]]:
    """Each public function's and class's argument names, from the objects themselves."""
    import bgjax

    arguments = {}
    for name in public_names():
        obj = getattr(bgjax, name)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue  # a constant, or a type alias such as `WheelLayout`
        if inspect.isclass(obj) and issubclass(obj, enum.Enum):
            continue  # an enumeration's interface is its members, not a call signature
        try:
            signature = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        arguments[name] = [p for p in signature.parameters if p != "self"]
    return arguments


_SIGNATURE = re.compile(r'<div class="doc-signature[^"]*">(.*?)</div>', re.S)
_TAG = re.compile(r"<[^>]+>")


def on_page_content(content: str, page, config, files) -> str:
    names = _ENTRY.findall(page.markdown or "")
    if not names:
        return content
    arguments = _callables()
    problems = _signature_problems
    for name in names:
        if name not in arguments:
            continue
        anchor = content.find(f'id="bgjax.{name}"')
        if anchor < 0:
            problems.append(f"{name} ({page.file.src_uri}): no entry")
            continue
        # the entry's own signature: before the next heading (a member's, or the next entry's)
        end = content.find('class="doc doc-heading"', content.find(">", anchor))
        match = _SIGNATURE.search(content, anchor, end if end >= 0 else len(content))
        text = html.unescape(_TAG.sub("", match.group(1))) if match else ""
        absent = [a for a in arguments[name] if not re.search(rf"\b{re.escape(a)}\b", text)]
        if not match or absent:
            problems.append(f"{name} ({page.file.src_uri}): its signature lacks {absent or 'all'}")
    return content


def on_post_build(config) -> None:
    if _signature_problems:
        raise PluginError("reference entries: " + "; ".join(_signature_problems))
