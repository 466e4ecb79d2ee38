"""A worker killed by a fatal signal, and its test run once more alone.

With `-n 2`, a crash in native code (XLA's compiler or runtime) takes its pytest-xdist worker
down and fails whatever test it was running, with no traceback of ours. Where every failure of
a run is such a crash, the crashed tests run once more, alone, in a fresh process: a crash that
repeats still fails the suite; one that does not is reported (the summary names the test) and
the suite passes. Any ordinary failure fails the suite as before, and nothing is rerun.

These are pytest hooks; tests/conftest.py imports them.
"""

import subprocess
import sys

import pytest

#: Worker crashes rerun at most: more than this is not a stray crash.
_MAX_CRASH_RERUNS = 3
_crashed: list[str] = []
_failed: list[str] = []
_finished: set[str] = set()  # tests that ran to their end (teardown) or crashed
_rerun: dict[str, object] = {}


def pytest_runtest_logreport(report):
    if report.when in ("teardown", "???"):
        _finished.add(report.nodeid)
    if report.failed:
        # pytest-xdist reports a crashed worker's test with `when="???"`.
        (_crashed if report.when == "???" else _failed).append(report.nodeid)


def pytest_collectreport(report):
    if report.failed:  # a file that does not import: an ordinary failure
        _failed.append(report.nodeid)


def pytest_sessionfinish(session, exitstatus):
    if hasattr(session.config, "workerinput") or not _crashed or _failed:
        return  # a worker, no crash, or an ordinary failure beside it
    # Only a run that went to its end with failed tests: an interrupted one (Ctrl-C, xdist's
    # "maximum crashed workers reached") has tests that never ran, and keeps its status.
    if exitstatus != pytest.ExitCode.TESTS_FAILED or session.shouldstop or session.shouldfail:
        return
    if len(_finished) < session.testscollected:  # xdist stopped after a crash: tests never ran
        return
    if len(_crashed) > _MAX_CRASH_RERUNS:
        return
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist"]
    result = subprocess.run([*command, *_crashed], cwd=session.config.rootpath,
                            capture_output=True, text=True)  # fmt: skip
    _rerun.update(tests=list(_crashed), returncode=result.returncode, output=result.stdout)
    if result.returncode == 0:
        session.exitstatus = pytest.ExitCode.OK


def pytest_terminal_summary(terminalreporter):
    if not _rerun:
        return
    tr = terminalreporter
    passed = _rerun["returncode"] == 0
    tr.section("tests whose worker crashed, run again alone", sep="=", red=not passed,
               green=passed)  # fmt: skip
    for nodeid in _rerun["tests"]:
        tr.write_line(f"crashed its worker: {nodeid}")
    tr.write_line(str(_rerun["output"]).rstrip())
    verdict = "passed: the suite passes" if passed else "failed again: the suite fails"
    tr.write_line(f"run again alone, {verdict}")
