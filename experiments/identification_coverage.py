"""Identification coverage study: do `bgjax.fit`'s estimates and 95 % intervals hold on runs
as they are logged?

Synthetic 7-DOF runs from a generator written here with numpy and scipy only
(`experiments/_reference.py`: Newton–Euler matrices, an ISO 8608 road as a sum of cosines,
`scipy.signal.lsim`), never `bgjax.simulate`: class C at 15 m/s, 20 s at 200 Hz, the car
meeting the road at rest (state zero while the road starts 1–2 cm up, as a run logged
mid-drive looks to a model that assumes equilibrium), heave, roll and pitch accelerations and
the four suspension deflections. Each run fits the per-corner `k_s` and `b_s` (8 parameters)
from a start 20–40 % off, with the default fit (initial state estimated, HAC intervals), in
two noise cases:

- (a) white: 5 % white noise (of each channel's standard deviation);
- (b) coloured: 5 % noise through a 2nd-order low-pass filter at 8 Hz (a sensor and
  anti-alias chain), and a 1 % gain error on the heave accelerometer.

Reported per parameter and overall: the largest and median relative error and the coverage
of the 95 % intervals, with the classical (white-residual) intervals beside the robust ones.
Targets: (a) max error ≤ 1 % for every parameter, coverage in [90 %, 98 %]; (b) coverage
≥ 85 %.

`--quick` proves the script runs: 2 runs of 5 s at 100 Hz per case (coverage then means
nothing; `tests/test_identification_coverage.py` checks a small study).

    python -m experiments.identification_coverage [--quick] [--out DIR] [--force]
"""

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from experiments._common import (
    default_out_dir,
    figure_png,
    pass_fail,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)
from experiments._reference import (
    FULL_CAR_CHANNELS,
    REFERENCE_CAR,
    iso8608_tracks,
    simulate_full_car,
)

NAME = "identification_coverage"
TRUTH = REFERENCE_CAR
LABELS = tuple(f"k_s_{c}" for c in ("FL", "FR", "RL", "RR")) + tuple(
    f"b_s_{c}" for c in ("FL", "FR", "RL", "RR")
)
WHEELS = ("front_left", "front_right", "rear_left", "rear_right")
CASES = ("white", "coloured")
SPEED, ROAD_CLASS, NOISE, GAIN_ERROR, LOW_PASS_HZ = 15.0, "C", 0.05, 0.01, 8.0


def make_run(seed: int, case: str, *, duration: float, rate: float):
    """One synthetic run: `(ts, road (n, 4), measured (n, 7))` from the numpy generator."""
    import scipy.signal

    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    ts = np.arange(int(round(duration * rate)) + 1) * dt
    profile = iso8608_tracks(rng, ROAD_CLASS)
    wheelbase = TRUTH["a"] + TRUTH["b"]
    s = 20.0 + SPEED * ts  # start 20 m into the road
    road = np.stack([profile(s, 0), profile(s, 1), profile(s - wheelbase, 0),
                     profile(s - wheelbase, 1)], axis=1)  # fmt: skip
    # The car meets the road at rest: state zero while the road starts 1–2 cm up.
    road = road - road[0].mean() + rng.uniform(0.01, 0.02)
    clean = simulate_full_car(TRUTH, ts, road, np.zeros(14))
    white = rng.normal(size=clean.shape)
    if case == "white":
        noise = white
    else:
        sos = scipy.signal.butter(2, LOW_PASS_HZ, fs=rate, output="sos")
        noise = scipy.signal.sosfilt(sos, white, axis=0)
        noise = noise / noise.std(axis=0)
    measured = clean + NOISE * clean.std(axis=0) * noise
    if case == "coloured":
        measured[:, 0] *= 1.0 + GAIN_ERROR  # the heave accelerometer reads 1 % high
    return ts, road, measured


def ride_run(ts, road, measured, name):
    import jax.numpy as jnp

    import bgjax

    slope = np.diff(road, axis=0) / np.diff(ts)[:, None]
    inputs = bgjax.WheelInputs(
        ts=jnp.asarray(ts), elevation=jnp.asarray(road),
        elevation_rate=jnp.asarray(np.concatenate([slope, slope[-1:]], axis=0)),
        jump_ts=jnp.zeros(0), wheel_names=WHEELS,
    )  # fmt: skip
    units = ("m/s^2", "rad/s^2", "rad/s^2") + ("m",) * 4
    return bgjax.RideRun(inputs, jnp.asarray(measured), FULL_CAR_CHANNELS, units, name=name)


def start_values(seed: int) -> np.ndarray:
    """Per parameter, the truth times `1 ± U(0.2, 0.4)` with a random sign."""
    rng = np.random.default_rng(10_000 + seed)
    truth = truth_vector()
    return truth * (1 + rng.choice([-1.0, 1.0], truth.size) * rng.uniform(0.2, 0.4, truth.size))


def truth_vector() -> np.ndarray:
    return np.concatenate([TRUTH["k_s"], TRUTH["b_s"]])


def fit_run(run, p0, **options):
    """`bgjax.fit` of `k_s`, `b_s` from `p0`: `(estimate, std, classical_std, converged)`."""
    import equinox as eqx
    import jax.numpy as jnp

    import bgjax

    start = eqx.tree_at(lambda c: (c.k_s, c.b_s), bgjax.FullCar(**TRUTH),
                        (jnp.asarray(p0[:4]), jnp.asarray(p0[4:])))  # fmt: skip
    res = bgjax.fit(start, run, free=["k_s", "b_s"], **options)
    return res.estimate, res.std, res.classical_std, res.converged


def study(seeds, cases=CASES, *, duration: float, rate: float, progress=None, **options):
    """Fit every seed in every case: per case, arrays `estimate`, `std`, `classical_std`
    `(n_runs, 8)` and `converged` `(n_runs,)`."""
    out = {}
    for case in cases:
        rows = []
        for seed in seeds:
            ts, road, measured = make_run(seed, case, duration=duration, rate=rate)
            rows.append(fit_run(ride_run(ts, road, measured, f"{case}{seed}"),
                                start_values(seed), **options))  # fmt: skip
            if progress is not None:
                progress(case, seed)
        out[case] = {
            k: np.array([r[i] for r in rows])
            for i, k in enumerate(("estimate", "std", "classical_std", "converged"))
        }
    return out


def summarise(fits: dict) -> dict:
    """Per case: per parameter and overall max / median relative error, coverage of the 95 %
    intervals (robust and classical)."""
    truth = truth_vector()
    z95 = 1.959963984540054
    summary = {}
    for case, f in fits.items():
        err = np.abs(f["estimate"] / truth - 1)
        cover = np.abs(f["estimate"] - truth) <= z95 * f["std"]
        cover_classical = np.abs(f["estimate"] - truth) <= z95 * f["classical_std"]
        summary[case] = {
            "runs": int(err.shape[0]),
            "converged": int(np.sum(f["converged"])),
            "per_parameter": {
                label: {
                    "max_error": float(err[:, j].max()),
                    "median_error": float(np.median(err[:, j])),
                    "coverage": float(cover[:, j].mean()),
                    "coverage_classical": float(cover_classical[:, j].mean()),
                }
                for j, label in enumerate(LABELS)
            },
            "max_error": float(err.max()),
            "median_error": float(np.median(err)),
            "coverage": float(cover.mean()),
            "coverage_classical": float(cover_classical.mean()),
            "max_abs_z": float(np.max(np.abs(f["estimate"] - truth) / f["std"])),
        }
    return summary


def _plot(fits: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth = truth_vector()
    fig, axes = plt.subplots(1, len(fits), figsize=(6 * len(fits), 3.8), squeeze=False)
    for ax, (case, f) in zip(axes[0], fits.items()):
        z = (f["estimate"] - truth) / f["std"]
        for j in range(z.shape[1]):
            ax.plot(
                np.full(z.shape[0], j) + np.linspace(-0.25, 0.25, z.shape[0]),
                z[:, j],
                ".",
                ms=4,
                color="C0" if j < 4 else "C1",
            )
        ax.axhspan(-1.96, 1.96, color="0.9", zorder=0)
        ax.set_xticks(range(len(LABELS)), LABELS, rotation=45, fontsize=8)
        ax.set_ylabel("(estimate − truth) / std")
        ax.set_title(f"({case}) z-scores; the band is the 95 % interval", fontsize=9)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return figure_png(fig)


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run the study and write `identification_coverage.json`, `.md` and `.png`.

    **Arguments:** `quick` (2 runs of 5 s at 100 Hz), `out_dir` (default a new folder under
    `out/identification_coverage/`), `force` (replace existing result files).

    **Returns:** the results dict, with `"files"` naming the files written.
    """
    import jax

    jax.config.update("jax_enable_x64", True)

    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md", out / f"{NAME}.png"]
    refuse_existing(names, force)
    n_runs, duration, rate = (2, 5.0, 100.0) if quick else (50, 20.0, 200.0)
    t = time.perf_counter()
    with quick_compilation(quick):
        fits = study(range(n_runs), duration=duration, rate=rate)
    seconds = time.perf_counter() - t
    summary = summarise(fits)
    white, coloured = summary["white"], summary["coloured"]
    targets = {
        "(a) max error <= 1 % for every k_s, b_s": white["max_error"] <= 0.01,
        "(a) coverage in [90 %, 98 %]": 0.90 <= white["coverage"] <= 0.98,
        "(b) coverage >= 85 %": coloured["coverage"] >= 0.85,
    }
    results = {"quick": quick, "runs": n_runs, "duration_s": duration, "rate_hz": rate,
               "speed_m_s": SPEED, "road_class": ROAD_CLASS, "noise": NOISE,
               "gain_error": GAIN_ERROR, "low_pass_hz": LOW_PASS_HZ, "seconds": seconds,
               "summary": summary, "targets": targets}  # fmt: skip
    lines = [
        f"# Identification coverage ({'quick' if quick else 'full'}: {n_runs} runs of "
        f"{duration:g} s at {rate:g} Hz per case, {seconds:.0f} s)",
        "",
    ]
    for case, s in summary.items():
        lines += [
            f"## ({case}) {s['converged']}/{s['runs']} converged",
            "",
            "| parameter | max error | median error | coverage (HAC) | coverage (classical) |",
            "|---|---:|---:|---:|---:|",
        ]
        for label, p in s["per_parameter"].items():
            lines.append(
                f"| {label} | {100 * p['max_error']:.2f} % | "
                f"{100 * p['median_error']:.2f} % | {100 * p['coverage']:.0f} % | "
                f"{100 * p['coverage_classical']:.0f} % |"
            )
        lines += [
            f"| all | {100 * s['max_error']:.2f} % | {100 * s['median_error']:.2f} % | "
            f"{100 * s['coverage']:.1f} % | {100 * s['coverage_classical']:.1f} % |",
            "",
        ]
    lines += [f"- {k}: {pass_fail(v)}" for k, v in targets.items()] + [""]
    table = "\n".join(lines)
    files = write_outputs(names, (json.dumps(results, indent=1) + "\n", table, _plot(fits)))
    print(table)
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="2 runs of 5 s at 100 Hz"))
