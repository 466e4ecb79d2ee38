"""Every script in `experiments/` runs in quick mode and writes well-formed results.

Discovery: each module `experiments/<name>.py` (not starting with `_`) that defines `main` is
run once as `main(quick=True, out_dir=<tmp>/<name>)`; it must write at least one file there, and
every JSON file it writes must parse and hold only finite numbers. The benchmarks' results are
then checked in detail: their keys, what a quick run leaves out (reported as SKIP), and the
correctness numbers they measure against exact or tight reference solutions (which do not
depend on how busy the machine is, unlike their timings).
"""

import importlib
import json
import math
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "experiments"


def _script_names() -> list[str]:
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    names = []
    for path in sorted(EXPERIMENTS.glob("*.py")):
        if path.stem.startswith("_"):
            continue
        module = importlib.import_module(f"experiments.{path.stem}")
        if callable(getattr(module, "main", None)):
            names.append(path.stem)
    return names


SCRIPTS = _script_names()
_RUNS: dict[str, tuple[Path, object]] = {}


@pytest.fixture(scope="module")
def run_script(tmp_path_factory):
    """Run a script's quick mode once per test module and return `(out_dir, main's result)`."""

    def run(name: str):
        if name not in _RUNS:
            out = tmp_path_factory.mktemp("experiments") / name
            module = importlib.import_module(f"experiments.{name}")
            _RUNS[name] = (out, module.main(quick=True, out_dir=out))
        return _RUNS[name]

    return run


def _reject_constant(name):
    raise ValueError(f"JSON holds the non-finite constant {name}")


def _non_finite(tree, where="") -> list[str]:
    if isinstance(tree, dict):
        return [w for k, v in tree.items() for w in _non_finite(v, f"{where}.{k}")]
    if isinstance(tree, list):
        return [w for i, v in enumerate(tree) for w in _non_finite(v, f"{where}[{i}]")]
    if isinstance(tree, float) and not math.isfinite(tree):
        return [where]
    return []


def test_experiments_are_discovered():
    assert "benchmark" in SCRIPTS


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_quick_mode_writes_well_formed_outputs(name, run_script):
    out, _ = run_script(name)
    files = [p for p in out.rglob("*") if p.is_file()]
    assert files, f"experiments/{name}.py wrote nothing into {out}"
    for path in files:
        assert path.stat().st_size > 0, f"{path} is empty"
        if path.suffix == ".json":
            data = json.loads(path.read_text(), parse_constant=_reject_constant)
            assert not _non_finite(data), f"{path}: non-finite values at {_non_finite(data)}"


def test_paired_speedup_times_both_sides_alike(monkeypatch):
    """Against a fake clock: rounds alternate which side goes first, each block starts with an
    untimed warm-up call (slow after the other side's block), an interruption inside a timed
    block counts in its mean (as one in the slow call counts in its time), and the speed-up is
    the median of the rounds' ratios."""
    from experiments._common import paired_speedup

    clock, calls = [0.0], []
    # Per round: the slow side's warm-up, then its timed call (round 3's interrupted).
    slow_times = iter([9.0, 1.0, 9.0, 1.2, 9.0, 0.8, 9.0, 5.0, 9.0, 1.0])
    # Per round: a warm-up call, then five timed ones (round 1's last one interrupted).
    fast_times = iter(([0.5] + [0.01] * 5) + ([0.5] + [0.01] * 4 + [0.06])
                      + ([0.5] + [0.01] * 5) * 3)  # fmt: skip

    def slow():
        calls.append("s")
        clock[0] += next(slow_times)

    def fast():
        calls.append("f")
        clock[0] += next(fast_times)

    monkeypatch.setattr(time, "perf_counter", lambda: clock[0])
    out = paired_speedup(fast, slow, pairs=5, inner=5, warmup=1)
    slow_block, fast_block = "ss", "f" * 6
    assert "".join(calls) == (slow_block + fast_block + fast_block + slow_block) * 2 + (
        slow_block + fast_block
    )
    # Ratios 100, 1.2 / 0.02 = 60, 80, 500, 100: the warm-up calls count nowhere.
    assert out["pairs"] == 5 and out["inner"] == 5 and out["warmup"] == 1
    assert out["speedup"] == pytest.approx(100.0)
    assert out["ratio_min"] == pytest.approx(60.0) and out["ratio_max"] == pytest.approx(500.0)
    assert out["fast_s"] == pytest.approx(0.01) and out["slow_s"] == pytest.approx(1.0)
    assert out["ratio_of_medians"] == pytest.approx(100.0)
    # By default the fast block lasts about as long as one slow call (at least five calls).
    slow_times, fast_times = iter([0.5] * 100), iter([0.01] * 10_000)
    out = paired_speedup(fast, slow, pairs=3)
    assert out["inner"] == 50 and out["speedup"] == pytest.approx(50.0)
    slow_times = iter([0.02] * 100)
    assert paired_speedup(fast, slow, pairs=1)["inner"] == 5


METHODS = ("bgjax_single", "bgjax_batched", "scipy_lsim", "control_forced_response",
           "scipy_solve_ivp_rk45", "bgjax_diffrax_tsit5")  # fmt: skip


def test_benchmark_results(run_script):
    out, returned = run_script("benchmark")
    data = json.loads((out / "benchmark.json").read_text())
    keys = (
        "config device problem reference methods single_vs_lsim_paired gradient targets "
        "nonlinear_half_car gpu quick sweep vmap_vs_single_paired"
    )
    assert set(keys.split()) <= set(data)
    assert data["quick"] is True
    assert data["device"]["cpu_count"] >= 1 and data["device"]["jax_devices"]
    p = data["problem"]
    assert p["n_states"] == 14 and p["n_times"] == 1001 and p["time_step_s"] == pytest.approx(1e-3)
    assert set(data["methods"]) == set(METHODS)
    for name, m in data["methods"].items():
        assert m["time_per_profile_s"] > 0 and m["first_call_s"] > 0, name
        assert m["speedup_vs_lsim"] > 0, name
    assert data["methods"]["bgjax_batched"]["n_profiles"] == 16
    pair = data["single_vs_lsim_paired"]
    assert pair["pairs"] == data["config"]["repeats_fast"]
    assert pair["fast_s"] > 0 and pair["slow_s"] > 0
    assert pair["ratio_of_medians"] == pytest.approx(pair["slow_s"] / pair["fast_s"])
    # The exact solution agrees with DOP853 at rtol 1e-12 ...
    assert data["reference"]["dop853_relative_difference"] < 1e-9
    # ... and every method that is exact for the same input agrees with it: bgjax's exact path
    # (one profile and the batch) and lsim / forced_response on the shifted state, which shows
    # they were given the same input.
    for name in ("bgjax_single", "bgjax_batched", "scipy_lsim", "control_forced_response"):
        assert data["methods"][name]["relative_error"] < 1e-10, name
    # The adaptive solvers at rtol 1e-6 are close, not exact.
    assert data["methods"]["bgjax_diffrax_tsit5"]["relative_error"] < 1e-3
    assert data["methods"]["scipy_solve_ivp_rk45"]["relative_error"] < 1e-2
    g = data["gradient"]
    assert g["all_finite"] and g["gradient_s"] > 0 and g["gradient_first_call_s"] > 0
    assert g["n_parameters"] > 0
    # The reverse-mode gradient agrees with a central difference of the scalar.
    assert g["finite_difference_check_k_s"] < 1e-5
    # The sweep: its metrics are the floor's (the same recursion, assembled independently in
    # the benchmark) to round-off; a quick run leaves out the trajectory route.
    sweep = data["sweep"]
    assert sweep["all_succeeded"] and sweep["n_members"] == 4
    assert sweep["streaming_vs_floor"] < 1e-9
    assert sweep["streaming_s_per_member"] > 0 and sweep["floor_s_per_member"] > 0
    assert sweep["streaming_vs_trajectory"] is None
    assert data["vmap_vs_single_paired"]["n_profiles"] == 16
    statuses = {t["key"]: t["status"] for t in data["targets"]}
    assert len(statuses) == 10 and set(statuses.values()) <= {"PASS", "FAIL", "SKIP"}
    # A quick run does not compile the forward scalar on its own (its finite differences come
    # from the one-profile simulation): no forward time, no ratio, and the target SKIPs.
    assert data["config"]["time_forward"] is False
    assert g["forward_s"] is None and g["ratio"] is None
    assert statuses["gradient_forward_ratio"] == "SKIP"
    # A quick run leaves the nonlinear half car to experiments/nonlinear_benchmark.py.
    assert statuses["nonlinear_half_car_speedup_vs_solve_ivp"] == "SKIP"
    assert data["nonlinear_half_car"]["status"] == "skipped"
    # Everything else is measured in a quick run too.
    assert [k for k, v in statuses.items() if v == "SKIP"] == [
        "gradient_forward_ratio",
        "sweep_metrics_vs_trajectory",
        "nonlinear_half_car_speedup_vs_solve_ivp",
    ]
    upper_bounds = {"batched_ms_per_profile", "bgjax_relative_error", "gradient_forward_ratio",
                    "single_first_call_s", "sweep_vs_floor", "vmap_vs_single",
                    "sweep_metrics_vs_trajectory"}  # fmt: skip
    for t in data["targets"]:
        assert (t["status"] == "SKIP") == (t["measured"] is None), t
        if t["status"] != "SKIP":
            if t["key"] in upper_bounds:
                passed = t["measured"] <= t["threshold"]
            else:
                passed = t["measured"] >= t["threshold"]
            assert (t["status"] == "PASS") == passed, t
    table = (out / "benchmark.md").read_text()
    for t in data["targets"]:
        assert t["target"] in table
    for m in data["methods"].values():
        assert m["label"] in table
    assert returned["files"] == [str(out / "benchmark.json"), str(out / "benchmark.md")]


def test_nonlinear_benchmark_results(run_script):
    out, returned = run_script("nonlinear_benchmark")
    data = json.loads((out / "nonlinear_benchmark.json").read_text())
    assert data["quick"] is True
    (run,) = data["simulation"]["runs"]  # one tolerance in a quick run
    assert run["rtol"] == 1e-6 and run["bgjax_s"] > 0 and run["scipy_s"] > 0
    # The speed-up is the median of alternating rounds' ratios: one round in a quick run, whose
    # ratio is that of the two reported times.
    assert run["timing_rounds"] == 1
    assert run["speedup"] == pytest.approx(run["scipy_s"] / run["bgjax_s"])
    # Both routes against the tight DOP853 reference of the numpy model.
    assert run["bgjax_error"] < 1e-4 and run["scipy_error"] < 1e-2
    # A quick run leaves the batched simulation out.
    assert run["batch_size"] is None and run["bgjax_batched_s_per_run"] is None
    ident = data["identification"]
    assert ident["parameters"] == ["geometry.r1", "geometry.r4"]
    # A quick run fits with the scipy route alone: it recovers the link lengths from the
    # noisy record, and the independent evaluator scores its estimate.
    assert ident["bgjax"]["status"] == "skipped"
    assert ident["scipy"]["success"] and ident["scipy"]["max_relative_error"] < 1e-2
    assert 0 < ident["scipy"]["reference_cost"] < 1e-2
    statuses = {t["key"]: t["status"] for t in data["targets"]}
    assert statuses == {
        "simulation_speedup": statuses["simulation_speedup"],
        "simulation_accuracy": statuses["simulation_accuracy"],
        "fit_speedup_excluding_compile": "SKIP",
        "fit_speedup_including_compile": "SKIP",
        "fit_accuracy": "SKIP",
    }
    assert statuses["simulation_speedup"] in ("PASS", "FAIL")
    # bgjax at rtol 1e-6 is closer to the DOP853 reference than RK45 at the same tolerance.
    assert statuses["simulation_accuracy"] == "PASS"
    table = (out / "nonlinear_benchmark.md").read_text()
    assert "not run (quick)" in table
    for t in data["targets"]:
        assert t["target"] in table
    assert returned["files"] == [str(out / "nonlinear_benchmark.json"),
                                 str(out / "nonlinear_benchmark.md")]  # fmt: skip


def test_benchmark_refuses_to_overwrite(run_script):
    out, _ = run_script("benchmark")
    before = (out / "benchmark.json").read_bytes()
    benchmark = importlib.import_module("experiments.benchmark")
    with pytest.raises(FileExistsError, match="benchmark.json exists"):
        benchmark.main(quick=True, out_dir=out)
    assert (out / "benchmark.json").read_bytes() == before


def test_half_car_matrices_are_checked_symbolically(run_script):
    pytest.importorskip("sympy", reason="the symbolic check needs sympy (dev extra)")
    out, _ = run_script("half_car_matrices")
    data = json.loads((out / "half_car_matrices.json").read_text())
    symbolic = data["half_car"]["symbolic"]
    assert symbolic["done"]
    entries = [e for matrix in ("K", "B") if matrix in symbolic
               for e in symbolic[matrix].values()]  # fmt: skip
    assert len(entries) >= 16
    # The corrected seed equals the independent derivation everywhere; the print does not.
    assert all(e["corrected_equals_derivation"] for e in entries)
    assert not all(e["printed_equals_derivation"] for e in entries)
