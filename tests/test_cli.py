"""The command line: each subcommand runs end to end, and every user error is one line."""

import json
import os

import numpy as np
import pytest

from bgjax.cli import main


def test_demo_prints_both_kinematic_matrices_and_their_check(capsys):
    assert main(["kinematics"]) == 0
    out = capsys.readouterr().out
    assert "Swing axle" in out and "Double wishbone" in out
    assert out.count("max |A_m - jacfwd(position kinematics)|") == 2
    assert "A_m equals the Jacobian of the position kinematics: yes" in out


def test_fit_without_data_fits_the_shipped_sample(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["fit", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "truth" in text and "95% interval" in text
    record = json.loads((out / "result.json").read_text())
    assert record["converged"]
    for p in record["parameters"]:
        assert abs(p["estimate"] / p["truth"] - 1) < 0.02, p
        assert p["lower95"] < p["estimate"] < p["upper95"]
    for name in (
        "table.txt",
        "convergence.png",
        "half_car_class_c_channels.png",
        "half_car_class_c_residual_spectrum.png",
    ):
        assert (out / name).stat().st_size > 0
    # An existing report is never replaced without --force.
    before = (out / "result.json").read_bytes()
    assert main(["fit", "--out", str(out)]) == 2
    assert (out / "result.json").read_bytes() == before


def test_design_with_its_defaults_makes_a_better_car_within_every_limit(tmp_path, capsys):
    out = tmp_path / "design"
    assert main(["design", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "VIOLATED" not in text and "infeasible" not in text
    record = json.loads((out / "design.json").read_text())
    design = record["design"]
    assert record["evaluation"] == "spectral" and design["satisfied"]
    assert design["comfort"] < 0.95 * design["start_comfort"]
    limits = design["constraints"]
    assert set(limits) == {
        "working_space_rms",
        "tyre_load_ratio",
        "static_sag",
        "body_bounce_frequency",
    }
    assert all(c["satisfied"] for c in limits.values())
    assert limits["static_sag"]["worst"] <= 0.2 * 1.001  # the spring is not 655 N/m
    assert 1.0 <= limits["body_bounce_frequency"]["worst"] <= 2.0
    assert (out / "table.txt").exists() and (out / "history.png").stat().st_size > 0
    assert main(["design", "--out", str(out)]) == 2  # never replaced without --force


def test_ride_prints_the_spectral_metrics_per_speed_and_plots(tmp_path, capsys):
    import bgjax

    out = tmp_path / "ride"
    argv = ["ride", "--road-class", "C", "--speeds", "10:40:7", "--out", str(out)]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    head = lines[1].split()
    assert head[:3] == ["speed", "[m/s]", "comfort_wk"]
    rows = [line.split() for line in lines[2:9]]
    assert [float(r[0]) for r in rows] == [10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0]
    exact = bgjax.spectral_ride_metrics(
        bgjax.example_full_car(), 20.0, road_class="C", tracks=bgjax.IndependentTracks()
    )
    np.testing.assert_allclose(float(rows[2][1]), float(exact["comfort_wk"]), rtol=1e-4)
    record = json.loads((out / "ride.json").read_text())
    np.testing.assert_allclose(
        record["metrics"]["tyre_load_ratio_RL"][2], exact["tyre_load_ratio_RL"], rtol=1e-10
    )
    for name in ("transmissibility.png", "wk_psd.png", "table.txt"):
        assert (out / name).stat().st_size > 0
    assert main(argv) == 2  # never replaced without --force
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ride"]  # no temporaries left


def test_ride_and_design_input_errors_are_one_line(tmp_path, capsys):
    cases = [
        (["ride", "--speeds", "0:30:4"], "--speeds must be positive"),
        (["ride", "--speeds", "10:x:3"], "--speeds must be comma-separated numbers or FROM:TO"),
        (["ride", "--road-class", "Z"], "--road-class must be ISO 8608 classes A to H"),
        (["ride", "--road-class", "B,C"], "--road-class takes one ISO 8608 class"),
        (["design", "--speeds=-10,20"], "--speeds must be positive"),
        (["design", "--bounce-frequency", "2:1"], "--bounce-frequency must satisfy"),
        (["design", "--road-classes", "C,Q"], "--road-classes must be ISO 8608 classes"),
    ]
    for argv, words in cases:
        line = _user_error(capsys, tmp_path, argv)
        assert words in line, line


# ---------------------------------------------------------------------------------------------
# user errors: one line `error: ...` on stderr, exit status 2, no traceback, no output folder

QUARTER_HEADER = ["time", "road", "sprung_acceleration", "tyre_load"]
QUARTER_UNITS = {"time": "s", "road": "m", "sprung_acceleration": "m/s^2", "tyre_load": "N"}


def _quarter_csv(folder, stem="run", ts=None, units=None, cell=None, sidecar=True):
    """A quarter-car CSV with its sidecar, written by hand as docs/ride-data.md describes;
    `cell=(line, column, text)` replaces one cell (line 1 is the header)."""
    ts = 0.01 * np.arange(1200) if ts is None else ts
    rng = np.random.default_rng(0)
    table = np.column_stack(
        [
            ts,
            0.01 * rng.normal(size=ts.size),
            rng.normal(size=ts.size),
            1e3 * rng.normal(size=ts.size),
        ]
    )
    lines = [",".join(QUARTER_HEADER)] + [",".join(repr(float(x)) for x in row) for row in table]
    if cell is not None:
        line, column, text = cell
        cells = lines[line - 1].split(",")
        cells[column] = text
        lines[line - 1] = ",".join(cells)
    path = folder / f"{stem}.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    if sidecar:
        meta = {
            "layout": "quarter_car",
            "road_input": "wheels",
            "units": {**QUARTER_UNITS, **(units or {})},
        }
        (folder / f"{stem}.json").write_text(json.dumps(meta), encoding="utf-8")
    return path


def _user_error(capsys, tmp_path, argv) -> str:
    """Run the command; check the error's form and that nothing was written; its message."""
    out = tmp_path / "report"
    before = set(tmp_path.iterdir())
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err and "np." not in err, err
    assert not out.exists() and set(tmp_path.iterdir()) == before  # no folder, no temporary
    return lines[0]


def test_a_nan_cell_names_file_row_and_column(tmp_path, capsys):
    path = _quarter_csv(tmp_path, cell=(8, 2, "nan"))
    line = _user_error(capsys, tmp_path, ["fit", str(path), "--model", "quarter-car"])
    assert "run.csv, row 8, column 'sprung_acceleration'" in line and "not a finite" in line


def test_a_missing_sidecar_is_named(tmp_path, capsys):
    path = _quarter_csv(tmp_path, sidecar=False)
    line = _user_error(capsys, tmp_path, ["fit", str(path), "--model", "quarter-car"])
    assert "run.csv" in line and "no sidecar" in line and "run.json" in line


def test_an_unknown_unit_names_the_sidecar_and_column(tmp_path, capsys):
    path = _quarter_csv(tmp_path, units={"tyre_load": "kg"})
    line = _user_error(capsys, tmp_path, ["fit", str(path), "--model", "quarter-car"])
    assert "run.json, column 'tyre_load'" in line and "'kg' is not a unit of force" in line


def test_a_dropped_sample_is_reported_at_its_row(tmp_path, capsys):
    # sample 998 dropped: line 1000 (the header is line 1) holds the sample after the gap
    path = _quarter_csv(tmp_path, ts=np.delete(0.01 * np.arange(1200), 998))
    line = _user_error(capsys, tmp_path, ["fit", str(path), "--model", "quarter-car"])
    assert "run.csv, row 1000, column 'time'" in line and "not uniform" in line
    assert "0.02 s" in line and "median step 0.01 s" in line


def test_a_path_that_does_not_exist_says_so(tmp_path, capsys):
    for name in ("absent.csv", "absent_folder"):
        line = _user_error(capsys, tmp_path, ["fit", str(tmp_path / name)])
        assert name in line and "no such file or directory" in line
        assert "unknown file type" not in line
    line = _user_error(capsys, tmp_path, ["fit", "--start", str(tmp_path / "absent.json")])
    assert "absent.json: no such file or directory" in line and "Errno" not in line


def test_a_free_parameter_the_model_lacks_lists_those_it_has(tmp_path, capsys):
    path = _quarter_csv(tmp_path)
    line = _user_error(
        capsys, tmp_path, ["fit", str(path), "--model", "quarter-car", "--free", "k_s,k_x"]
    )
    assert "--free: 'k_x' is not a parameter of the quarter-car model" in line
    assert "m_s, m_u, k_s, b_s, k_t, b_t" in line
    line = _user_error(
        capsys, tmp_path, ["fit", str(path), "--model", "quarter-car", "--free", "k_s=1:x"]
    )
    assert "bounds of 'k_s' must read lo:hi" in line
    line = _user_error(capsys, tmp_path, ["design", "--free", "k_1"])
    assert "'k_1' is not a parameter of the quarter-car model" in line


def test_ride_data_of_another_layout_names_the_model_that_fits(tmp_path, capsys):
    path = _quarter_csv(tmp_path)
    for model in ("full-car", "half-car"):
        line = _user_error(capsys, tmp_path, ["fit", str(path), "--model", model])
        assert "run.csv" in line and "'quarter_car' ride data" in line
        assert f"--model {model} does not fit" in line and "pass --model quarter-car" in line


def test_debug_shows_the_traceback(tmp_path, capsys):
    from bgjax import RideDataError

    path = _quarter_csv(tmp_path, cell=(8, 2, "nan"))
    for argv in (["--debug", "fit", str(path)], ["fit", str(path), "--debug"]):
        with pytest.raises(RideDataError, match="row 8"):
            main([*argv, "--model", "quarter-car", "--out", str(tmp_path / "report")])
    assert not (tmp_path / "report").exists()


def test_usage_errors_are_one_line_too(capsys):
    with pytest.raises(SystemExit) as info:
        main(["fit", "--model", "bicycle"])
    assert info.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "'bicycle'" in lines[0]


def test_initial_state_reaches_fit(tmp_path, monkeypatch):
    import bgjax

    class Reached(Exception):  # not a user error: it must come through, traceback and all
        pass

    seen = []

    def fake_fit(model, runs, **kwargs):
        seen.append(kwargs["initial_state"])
        raise Reached

    monkeypatch.setattr(bgjax, "fit", fake_fit)
    path = _quarter_csv(tmp_path)
    argv = ["fit", str(path), "--model", "quarter-car", "--out", str(tmp_path / "report")]
    for extra in (["--initial-state", "equilibrium"], []):
        with pytest.raises(Reached):
            main(argv + extra)
    assert seen == ["equilibrium", "estimate"]
    assert not (tmp_path / "report").exists()


def test_the_program_caches_its_compiled_programs(tmp_path):
    """`bgjax` as a program (not `main` called in a test) turns on JAX's persistent cache in
    BGJAX_CACHE_DIR, and runs equinox's checks without host callbacks (which JAX cannot
    cache): a failed check gives NaN there, where a library call raises."""
    import subprocess
    import sys

    script = (
        "import sys, jax, jax.numpy as jnp, equinox as eqx\n"
        "from bgjax.cli import configure_process\n"
        "print(configure_process())\n"
        "f = eqx.filter_jit(lambda x: eqx.error_if(x, x < 0, 'negative') + 1.0)\n"
        "print(float(f(jnp.asarray(-2.0))))\n"
    )
    env = dict(os.environ, BGJAX_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("EQX_ON_ERROR", None)
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, check=True, timeout=300).stdout.split()  # fmt: skip
    assert out == [str(tmp_path / "cache"), "nan"]
    assert any((tmp_path / "cache").iterdir())
    env["BGJAX_CACHE_DIR"] = "off"
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, check=True, timeout=300).stdout.split()  # fmt: skip
    assert out[0] == "None"


def test_a_second_run_loads_the_traced_programs_and_prints_the_same(tmp_path):
    """`bgjax kinematics` twice with one cache: the first run stores its traced program, the
    second loads it (no file is written again) and prints the same, digit for digit."""
    import subprocess
    import sys

    env = dict(os.environ, BGJAX_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("EQX_ON_ERROR", None)

    def run():
        return subprocess.run([sys.executable, "-m", "bgjax", "kinematics"], env=env,
                              capture_output=True, text=True, check=True, timeout=300)  # fmt: skip

    first = run().stdout
    programs = tmp_path / "cache" / "programs"
    stored = {p.name: p.stat().st_mtime_ns for p in programs.glob("*.bin")}
    assert any(name.startswith("_kinematic_checks-") for name in stored), sorted(stored)
    assert run().stdout == first
    assert {p.name: p.stat().st_mtime_ns for p in programs.glob("*.bin")} == stored


def test_the_program_exits_with_its_output_flushed_and_its_exit_handlers_run(tmp_path):
    """`run` leaves without the interpreter's finalisation: what it printed arrives whole
    through a pipe, `atexit` handlers still run, and the exit status is `main`'s."""
    import subprocess
    import sys

    script = (
        "import atexit, sys\n"
        "atexit.register(lambda: print('handler ran', file=sys.stderr))\n"
        "from bgjax.cli import run\n"
        "sys.argv = ['bgjax'] + sys.argv[1:]\n"
        "run()\n"
        "print('not reached', file=sys.stderr)\n"
    )
    env = dict(os.environ, BGJAX_CACHE_DIR="off")
    env.pop("PYTHONUNBUFFERED", None)  # block-buffered, as a user's pipe is

    def program(*args):
        return subprocess.run([sys.executable, "-c", script, *args], env=env,
                              capture_output=True, text=True, timeout=300)  # fmt: skip

    done = program("vehicle", "--model", "full-car")
    assert done.returncode == 0, done.stderr
    template = json.loads(done.stdout)  # the whole template, not a truncated buffer
    assert template["model"] == "FullCar" and "m_s" in template["parameters"]
    assert done.stderr.splitlines()[-1:] == ["handler ran"]  # after any warning of JAX's
    failed = program("fit", str(tmp_path / "absent.csv"))
    assert failed.returncode == 2
    assert failed.stderr.splitlines()[0].startswith("error: ")
    assert failed.stderr.splitlines()[-1] == "handler ran"
    assert "not reached" not in failed.stderr
