"""Every writer leaves the user's existing results intact when it is interrupted: a failure at
any step of a save (a disk that fills, a rename that fails) leaves each file as it was, both
files of a data file and its sidecar included, and no temporary behind; a report folder is
replaced whole or not at all."""

import os
import unittest.mock
from pathlib import Path

import numpy as np
import pytest
from test_ride_data import _full_run

import bgjax
from bgjax import _io

_REAL_REPLACE = os.replace


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _failing_replace(k: int):
    """`os.replace` that fails at its k-th call and works otherwise (so the restoring
    renames after the failure work as they would)."""
    calls = {"n": 0}

    def replace(src, dst):
        calls["n"] += 1
        if calls["n"] == k:
            raise OSError("rename failed")
        return _REAL_REPLACE(src, dst)

    return replace


def _save_ride_data(folder: Path, seed: int):
    return bgjax.save_ride_data(folder / "run.csv", _full_run(seed=seed), overwrite=True)


def _save_vehicle(folder: Path, seed: int):
    car = bgjax.example_quarter_car()
    car = bgjax.with_parameters(car, {"k_s": float(car.k_s) * (1.0 + 0.1 * seed)})
    return bgjax.save_vehicle(folder / "car.json", car, overwrite=True)


WRITERS = {"save_ride_data (CSV and sidecar)": _save_ride_data, "save_vehicle": _save_vehicle}


@pytest.mark.parametrize("name", WRITERS)
@pytest.mark.parametrize("step", range(1, 5))
def test_a_rename_failing_at_any_step_leaves_every_file_as_it_was(tmp_path, name, step):
    write = WRITERS[name]
    write(tmp_path, seed=0)
    before = _snapshot(tmp_path)
    with unittest.mock.patch.object(_io.os, "replace", _failing_replace(step)):
        try:
            write(tmp_path, seed=1)
        except OSError as error:
            assert "rename failed" in str(error)
        else:  # fewer renames than `step`: the save went through whole
            assert _snapshot(tmp_path) != before
            return
    assert _snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)  # no temporaries


@pytest.mark.parametrize("name", WRITERS)
def test_a_disk_failing_mid_write_leaves_every_file_as_it_was(tmp_path, name):
    write = WRITERS[name]
    write(tmp_path, seed=0)
    before = _snapshot(tmp_path)
    with unittest.mock.patch.object(_io.os, "fsync", side_effect=OSError("disk full")):
        with pytest.raises(OSError, match="disk full"):
            write(tmp_path, seed=1)
    assert _snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)


def test_a_save_without_overwrite_refuses_and_writes_nothing(tmp_path):
    bgjax.save_ride_data(tmp_path / "run.csv", _full_run(seed=0))
    (tmp_path / "run.csv").unlink()  # the sidecar alone is left: still refused, untouched
    before = _snapshot(tmp_path)
    with pytest.raises(FileExistsError, match="run.json exists"):
        bgjax.save_ride_data(tmp_path / "run.csv", _full_run(seed=1))
    assert _snapshot(tmp_path) == before


def _report(folder: Path, text: str):
    (folder / "table.txt").write_text(text)
    (folder / "result.json").write_text("{}")


@pytest.mark.parametrize("step", [1, 2])
def test_a_report_folder_is_replaced_whole_or_not_at_all(tmp_path, step):
    out = tmp_path / "report"
    with _io.replacing_folder(out, force=False) as folder:
        _report(folder, "old")
    # An error while the new report is written, then a rename failing at either step.
    with pytest.raises(RuntimeError):
        with _io.replacing_folder(out, force=True) as folder:
            _report(folder, "new")
            raise RuntimeError("plotting failed")
    with unittest.mock.patch.object(_io.os, "replace", _failing_replace(step)):
        with pytest.raises(OSError, match="rename failed"):
            with _io.replacing_folder(out, force=True) as folder:
                _report(folder, "new")
    assert (out / "table.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report"]  # nothing else left behind
    with _io.replacing_folder(out, force=True) as folder:
        _report(folder, "new")
    assert (out / "table.txt").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["report"]
    with pytest.raises(FileExistsError, match="pass force=True"):
        with _io.replacing_folder(out, force=False):
            pass
    np.testing.assert_equal(sorted(p.name for p in out.iterdir()), ["result.json", "table.txt"])


@pytest.mark.parametrize("name", WRITERS)
def test_a_folder_that_cannot_be_written_gives_an_error_naming_the_target(tmp_path, name):
    # Simulated: the suite may run as root, which writes into read-only folders.
    write = WRITERS[name]
    write(tmp_path, seed=0)
    before = _snapshot(tmp_path)
    denied = PermissionError(13, "Permission denied")
    with unittest.mock.patch.object(_io.tempfile, "mkstemp", side_effect=denied):
        with pytest.raises(PermissionError, match=r"cannot write .*(run\.json|car\.json)"):
            write(tmp_path, seed=1)
    assert _snapshot(tmp_path) == before
    with unittest.mock.patch.object(_io.tempfile, "mkdtemp", side_effect=denied):
        with pytest.raises(PermissionError, match="cannot write .*report: Permission denied"):
            with _io.replacing_folder(tmp_path / "report", force=True):
                pass


@pytest.mark.parametrize("name", WRITERS)
def test_an_overwrite_never_leaves_a_target_missing(tmp_path, name):
    # A reader (or a crash) at any moment of the save finds the old file or the new one.
    write = WRITERS[name]
    written = write(tmp_path, seed=0)
    written = [written] if isinstance(written, Path) else list(written)
    seen = []

    def replace(src, dst):
        seen.append(all(Path(p).exists() for p in written))
        return _REAL_REPLACE(src, dst)

    with unittest.mock.patch.object(_io.os, "replace", replace):
        write(tmp_path, seed=1)
    assert seen and all(seen)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in written)


def test_a_disk_failing_on_the_second_file_leaves_both_as_they_were(tmp_path):
    _save_ride_data(tmp_path, seed=0)
    before = _snapshot(tmp_path)
    calls = {"n": 0}
    real_fsync = os.fsync

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError("disk full")
        return real_fsync(fd)

    with unittest.mock.patch.object(_io.os, "fsync", fsync):
        with pytest.raises(OSError, match="disk full"):
            _save_ride_data(tmp_path, seed=1)
    assert _snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)
