"""Identification benchmark: bgjax.fit against the route a user would take today.

The same synthetic data (the 7-DOF full car over an ISO 8608 class C road, 5 % sensor noise),
the same free parameters (k_s and b_s at each corner) and the same starts (±40 % away):

- bgjax: `bgjax.fit` (Levenberg–Marquardt through the exact simulation, forward-mode
  Jacobians), timed with and without its compilation;
- scipy: `scipy.optimize.least_squares` (trust-region reflective, finite-difference
  Jacobian) over `scipy.signal.lsim` of the same state space, fed the same input (the road
  displacement z0 linearly interpolated, its rate entering through a shifted state so that
  lsim's linear interpolation is exact, as in `experiments/benchmark.py`).

Both are scored by the largest relative parameter error against the truth. The targets:
bgjax at least 5× faster excluding compilation and no slower including it, at equal or
better accuracy. The data start in static equilibrium, which the scipy route assumes, so
bgjax is given the same assumption (`initial_state="equilibrium"`).

A full run also measures what an unknown initial state costs: the same fit with
`initial_state="estimate"` (variable projection, the default) against the equilibrium
assumption, seconds per iteration in alternating rounds (target: at most 1.5× slower). The
nonlinear-geometry case is in `experiments/nonlinear_benchmark.py`.

`--quick` proves the script runs, it does not measure: a 3 s record (its road synthesised by
one compiled call), the synthetic data made by the lsim route at the truth instead of
`bgjax.simulate` (one compilation fewer), everything compiled with most XLA optimisations off.

    python -m experiments.identification_benchmark [--quick] [--out DIR] [--force]
"""

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from experiments._common import (
    default_out_dir,
    jit_if_quick,
    pass_fail,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)

NAME = "identification_benchmark"


def _problem(quick: bool):
    import jax

    import bgjax

    truth = bgjax.example_full_car()

    def make_inputs(key):
        road = bgjax.iso8608_profile(
            key,
            length=30.0 if quick else 100.0,
            spacing=0.05,
            road_class="C",
            tracks=bgjax.IndependentTracks(),
        )
        return bgjax.wheel_inputs(road, 10.0, layout="full_car", wheelbase=2.6)

    inputs = jit_if_quick(quick, make_inputs)(jax.random.key(2))
    channels = ("heave_acceleration", "roll_acceleration", "pitch_acceleration") + tuple(
        f"suspension_deflection_{c}" for c in bgjax.CORNERS
    )
    want = np.concatenate([np.asarray(truth.k_s), np.asarray(truth.b_s)])
    if quick:  # the scipy route's simulation at the truth (exact for the same input too)
        sim = _lsim_model(truth, inputs, channels)(want)
    else:
        sim = np.asarray(bgjax.simulate(truth, inputs, outputs=channels).outputs)
    rng = np.random.default_rng(3)
    meas = sim + 0.05 * sim.std(axis=0) * rng.normal(size=sim.shape)
    run = bgjax.RideRun(inputs, meas, channels, ("m/s^2", "rad/s^2", "rad/s^2") + ("m",) * 4)
    sign = np.array([1.0, -1.0, 1.0, -1.0])
    k0 = np.asarray(truth.k_s) * (1 + 0.4 * sign)
    b0 = np.asarray(truth.b_s) * (1 - 0.4 * sign)
    return truth, run, channels, np.concatenate([k0, b0]), want


def _lsim_model(truth, road, channels):
    """`simulate(p)`: the channels over `road` by `scipy.signal.lsim` of the car's state space
    at `k_s = p[:4]`, `b_s = p[4:]`, from the static equilibrium."""
    import equinox as eqx
    import scipy.signal

    names = truth.linear_model().output_names
    rows = [names.index(c) for c in channels]
    ts = np.asarray(road.ts)
    z0 = np.asarray(road.elevation)
    slope = np.asarray(road.elevation_rate)

    def simulate(p):
        car = eqx.tree_at(lambda c: (c.k_s, c.b_s), truth, (p[:4], p[4:]))
        a, b, c, d = (np.asarray(x) for x in car.state_space())
        b_z, b_v = b[:, 7:11], b[:, 11:15]
        d_z, d_v = d[rows, 7:11], d[rows, 11:15]
        c = c[rows]
        # ẋ = A x + B_z z0 + B_v ż0 with x̃ = x − B_v z0: ẋ̃ = A x̃ + (B_z + A B_v) z0.
        system = scipy.signal.StateSpace(a, b_z + a @ b_v, c, d_z + c @ b_v)
        m, _, k = (np.asarray(x) for x in car.mbk())
        e, k_road, _ = (np.asarray(x) for x in car.linear_model().input_matrices())
        q0 = np.linalg.solve(k, k_road @ z0[0])
        x0 = np.concatenate([q0, np.zeros_like(q0)]) - b_v @ z0[0]
        _, y, _ = scipy.signal.lsim(system, z0, ts, X0=x0)
        return y + slope @ d_v.T

    return simulate


def _scipy_fit(truth, run, channels, p0):
    """least_squares over lsim, in log-parameters like bgjax, residuals normalised alike."""
    import scipy.optimize

    meas = np.asarray(run.measured)
    scale = 1.0 / (np.sqrt(np.mean(meas**2, axis=0)) * np.sqrt(meas.shape[0]))
    simulate = _lsim_model(truth, run.road, channels)

    def residuals(theta):
        return ((simulate(p0 * np.exp(theta)) - meas) * scale).reshape(-1)

    sol = scipy.optimize.least_squares(
        residuals, np.zeros(p0.size), method="trf", x_scale="jac", xtol=1e-10, ftol=1e-12
    )
    return p0 * np.exp(sol.x), int(sol.nfev)


def _variable_projection_cost(start, run, rounds: int = 7) -> dict:
    """Seconds per iteration of the same fit with the initial state estimated (variable
    projection) and assumed (equilibrium), in alternating rounds: each round runs both fits
    (compiled already) and times the iterations between the first and the last progress call,
    the setup and the covariance left out. The ratio is the median of the rounds' ratios."""
    import statistics

    import bgjax

    def per_iteration(initial_state):
        steps = []
        bgjax.fit(
            start,
            run,
            free=["k_s", "b_s"],
            initial_state=initial_state,
            progress=lambda n, loss: steps.append(time.perf_counter()),
        )
        return (steps[-1] - steps[0]) / max(len(steps) - 1, 1)

    per_iteration("estimate")  # compile
    est, eq, ratios = [], [], []
    for i in range(rounds):
        order = ("estimate", "equilibrium") if i % 2 == 0 else ("equilibrium", "estimate")
        times = {mode: per_iteration(mode) for mode in order}
        est.append(times["estimate"])
        eq.append(times["equilibrium"])
        ratios.append(times["estimate"] / times["equilibrium"])
    return {"rounds": rounds, "estimate_s": statistics.median(est),
            "equilibrium_s": statistics.median(eq),
            "slowdown_per_iteration": statistics.median(ratios), "ratio_min": min(ratios),
            "ratio_max": max(ratios)}  # fmt: skip


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run both fits and write `identification_benchmark.json` and `.md`.

    **Arguments:** `quick` (a 3 s record instead of 10 s, data from the lsim route, most XLA
    optimisations off: see the module's docstring),
    `out_dir` (default a new folder under `out/identification_benchmark/`), `force` (replace
    existing result files).

    **Returns:** the results dict, with `"files"` naming the files written.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    import equinox as eqx

    import bgjax

    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md"]
    refuse_existing(names, force)
    with quick_compilation(quick):
        truth, run, channels, p0, want = _problem(quick)
        start = eqx.tree_at(lambda c: (c.k_s, c.b_s), truth, (p0[:4], p0[4:]))

        # Iterations alone: from the end of the first (compiling) iteration to the last one,
        # scaled to all iterations; the total includes every compilation.
        steps = []
        t = time.perf_counter()
        # The scipy route starts from the static equilibrium (the data do): bgjax the same.
        first = bgjax.fit(
            start,
            run,
            free=["k_s", "b_s"],
            initial_state="equilibrium",
            progress=lambda n, loss: steps.append(time.perf_counter()),
        )
        bgjax_total = time.perf_counter() - t
        per_step = (steps[-1] - steps[0]) / max(len(steps) - 1, 1)
        bgjax_iterations = per_step * len(steps)
        # The scipy route takes its state space from bgjax's compiled closed forms: compile
        # them before its clock starts, so that scipy is timed on its own work.
        _lsim_model(truth, run.road, channels)(p0)
        t = time.perf_counter()
        scipy_p, nfev = _scipy_fit(truth, run, channels, p0)
        scipy_total = time.perf_counter() - t

    projection = None if quick else _variable_projection_cost(start, run)

    err_bgjax = float(np.max(np.abs(first.estimate / want - 1)))
    err_scipy = float(np.max(np.abs(scipy_p / want - 1)))
    results = {
        "quick": quick,
        "samples": int(run.measured.shape[0]),
        "parameters": list(first.labels),
        "truth": want.tolist(),
        "bgjax": {
            "estimate": first.estimate.tolist(),
            "max_relative_error": err_bgjax,
            "seconds_including_compile": bgjax_total,
            "seconds_iterations_only": bgjax_iterations,
            "iterations": first.n_steps,
        },
        "scipy": {
            "estimate": scipy_p.tolist(),
            "max_relative_error": err_scipy,
            "seconds": scipy_total,
            "function_evaluations": nfev,
        },
        "speedup_excluding_compile": scipy_total / bgjax_iterations,
        "speedup_including_compile": scipy_total / bgjax_total,
    }
    results["variable_projection"] = projection or {"status": "skipped (quick)"}
    results["targets"] = {
        "excluding compile >= 5x": results["speedup_excluding_compile"] >= 5,
        "including compile >= 1x": results["speedup_including_compile"] >= 1,
        "accuracy equal or better": err_bgjax <= err_scipy * 1.01 + 1e-6,
    }
    if projection is not None:
        results["targets"]["estimated initial state: iteration <= 1.5x"] = (
            projection["slowdown_per_iteration"] <= 1.5
        )
    table = "\n".join(
        [
            f"# Identification benchmark ({'quick' if quick else 'full'}, "
            f"{results['samples']} samples, 8 parameters)",
            "",
            "| route | seconds | max relative error |",
            "|---|---:|---:|",
            f"| bgjax.fit incl. compile | {bgjax_total:.2f} | {err_bgjax:.2e} |",
            f"| bgjax.fit iterations | {bgjax_iterations:.3f} | |",
            f"| scipy least_squares over lsim | {scipy_total:.2f} | {err_scipy:.2e} |",
            "",
        ]
        + (
            []
            if projection is None
            else [
                "Unknown initial state (variable projection) against the equilibrium assumption, "
                f"seconds per iteration, {projection['rounds']} alternating rounds:",
                "",
                f"- equilibrium: {projection['equilibrium_s']:.4f} s, estimated: "
                f"{projection['estimate_s']:.4f} s; "
                f"ratio {projection['slowdown_per_iteration']:.2f} "
                f"(rounds {projection['ratio_min']:.2f}–{projection['ratio_max']:.2f})",
                "",
            ]
        )
        + [f"- {k}: {pass_fail(v)}" for k, v in results["targets"].items()]
        + [""]
    )
    text = json.dumps(results, indent=1, allow_nan=False) + "\n"
    files = write_outputs(names, (text.encode(), table.encode()))
    print(table)
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="a 3 s record"))
