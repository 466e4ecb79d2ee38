"""The suite's own harness (tests/_crash_rerun.py): a test whose pytest-xdist worker dies of a
fatal signal runs once more alone; the suite passes only if that run passes and nothing else
failed."""

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("xdist", reason="the crash rerun is about pytest-xdist's workers")

# The harness's hooks alone (the suite's conftest would import JAX in every process).
CONFTEST = f"""
import sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from _crash_rerun import (
    pytest_collectreport, pytest_runtest_logreport, pytest_sessionfinish, pytest_terminal_summary
)
"""

# Aborts (SIGABRT, as a crash in native code would) while the marker file is absent.
CRASHES_ONCE = """
import os
from pathlib import Path

def test_crashes_once():
    marker = Path(__file__).with_name("crashed.marker")
    if not marker.exists():
        marker.write_text("")
        os.abort()
"""
CRASHES_ALWAYS = """
import os

def test_crashes_always():
    os.abort()
"""
FAILS = """
def test_fails():
    assert 1 == 2
"""
PASSES = """
def test_passes():
    assert True
"""


def _suite(tmp_path, *options, **files):
    (tmp_path / "conftest.py").write_text(CONFTEST)
    for name, text in files.items():
        (tmp_path / f"test_{name}.py").write_text(text)
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-n", "1", "-p", "no:cacheprovider", *options,
         str(tmp_path)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_a_crash_that_does_not_repeat_passes_and_is_reported(tmp_path):
    run = _suite(tmp_path, crashes_once=CRASHES_ONCE, passes=PASSES)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "crashed its worker: test_crashes_once.py::test_crashes_once" in run.stdout
    assert "run again alone, passed" in run.stdout


def test_a_crash_that_repeats_fails_the_suite(tmp_path):
    run = _suite(tmp_path, crashes_always=CRASHES_ALWAYS, passes=PASSES)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "run again alone, failed again" in run.stdout


def test_an_ordinary_failure_beside_a_crash_reruns_nothing(tmp_path):
    run = _suite(tmp_path, crashes_once=CRASHES_ONCE, fails=FAILS)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "run again alone" not in run.stdout


def test_a_run_stopped_by_a_crash_keeps_its_failing_status(tmp_path):
    # xdist stops at the first crash here: the other file's failures never run.
    run = _suite(tmp_path, "--max-worker-restart=0", crashes_once=CRASHES_ONCE, fails=FAILS)
    assert run.returncode != 0, run.stdout + run.stderr
    assert "run again alone" not in run.stdout


def test_a_file_that_does_not_import_beside_a_crash_reruns_nothing(tmp_path):
    run = _suite(tmp_path, "--continue-on-collection-errors", crashes_once=CRASHES_ONCE,
                 broken="import a_module_that_does_not_exist\n")  # fmt: skip
    assert run.returncode != 0, run.stdout + run.stderr
    assert "run again alone" not in run.stdout
