"""What the documentation site's strict build relies on (`make test` runs the build itself,
after the suite): its list of public names is the package's, and its checks fail where they
should. The build runs `docs/hooks/bgjax_docs.py`; here its functions run alone."""

import importlib.util
import json
from pathlib import Path

import pytest

import bgjax

ROOT = Path(__file__).resolve().parents[1]
pytest.importorskip("mkdocs", reason="the documentation checks need mkdocs (docs extra)")
_spec = importlib.util.spec_from_file_location("bgjax_docs", ROOT / "docs/hooks/bgjax_docs.py")
hooks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hooks)


def test_the_hook_reads_every_public_name():
    public = {
        name
        for name in dir(bgjax)
        if not name.startswith("_") and not type(getattr(bgjax, name)).__name__ == "module"
    }
    assert set(hooks.public_names()) == public == set(bgjax.__all__)


def test_every_public_name_has_one_reference_entry():
    entries = hooks._reference_entries(ROOT / "docs")
    assert sorted(entries) == sorted(hooks.public_names())
    assert all(len(pages) == 1 for pages in entries.values())


def test_a_missing_docstring_is_found():
    assert hooks._missing_docstrings(["simulate", "CORNERS"]) == []
    # `__version__` is no public name, and has no docstring: the check says so
    assert hooks._missing_docstrings(["__version__"]) == ["__version__ (in bgjax)"]


def test_a_stale_or_failed_executed_notebook_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv(hooks.EXECUTED_ENV, str(tmp_path))
    source = sorted(hooks.NOTEBOOK_DIR.glob("[0-9][0-9]_*.py"))[0]
    with pytest.raises(hooks.PluginError, match="has no executed copy"):
        hooks._executed_copy(source)
    notebook = {"metadata": {"bgjax": {"source_sha256": "0" * 64}}, "cells": []}
    copy = tmp_path / f"{source.stem}.ipynb"
    copy.write_text(json.dumps(notebook))
    with pytest.raises(hooks.PluginError, match="not executed from the current"):
        hooks._executed_copy(source)
    notebook["metadata"]["bgjax"]["source_sha256"] = hooks.source_digest(source)
    notebook["cells"] = [{"outputs": [{"output_type": "error", "ename": "ValueError"}]}]
    copy.write_text(json.dumps(notebook))
    with pytest.raises(hooks.PluginError, match="an error: ValueError"):
        hooks._executed_copy(source)
    notebook["cells"] = []
    copy.write_text(json.dumps(notebook))
    assert hooks._executed_copy(source) == copy


def test_the_command_line_reference_covers_every_command():
    text = hooks.cli_reference()
    for command in ("fit", "design", "vehicle", "kinematics"):
        assert f"## bgjax {command}\n" in text
        assert f"usage: bgjax {command}" in text
