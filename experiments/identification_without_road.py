"""Identification without a measured road: does `bgjax.fit` recover the suspension, the road
class and the road itself from ride data alone?

Synthetic 7-DOF runs from a generator written here with numpy and scipy only
(`experiments/_reference.py`: Newton–Euler matrices, an ISO 8608 road sampled exactly under
each wheel, its slope white above 0.011 cycles/m as ISO 8608's waviness 2 says,
`scipy.signal.lsim` with the road linear between samples), never `bgjax.simulate`: class C at
15 m/s, 30 s at 200 Hz, the car meeting the road at rest (state zero, the road starting
1–2 cm up), 5 % white noise (of each channel's standard deviation) on the heave, roll and
pitch accelerations, the four suspension deflections and the four wheel accelerations. Each
run is fitted twice from the same start (the per-corner `k_s`, `b_s` 20–40 % off):

- without the road (`road_input: "none"`): maximum likelihood with the road a latent ISO 8608
  process; the roughness `G_d(n0)` and the eleven noise variances are estimated too;
- with the road given (the measured-road fit, the default options), side by side.

Reported: per parameter the largest and median relative error and the coverage of the 95 %
intervals; the road class found in each run; the smoothed road's error against the true road
under each wheel, as RMS in the band 0.05–2 cycles/m (next to the true road's RMS in that
band); and the time per fit of each route. Targets: road-free `k_s`, `b_s` within 1 %,
coverage ≥ 85 %, the road class right in every run.

Speed: the median time of a whole road-free fit against the measured-road fit of the same
run (compiled programs reused from the second run on); target ≤ 5×.

`--quick` checks the generator only (one run of 4 s at 50 Hz against `bgjax.simulate` on
its road, reported as `generator_check`) and leaves the fits out, reported as SKIP: a
road-free fit compiles for about a minute, and `tests/test_road_free_fit.py` checks the fit.

    python -m experiments.identification_without_road [--quick] [--out DIR] [--force]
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
    ISO8608_ROUGHNESS,
    REFERENCE_CAR,
    full_car_state_space,
    iso8608_markov_track,
    iso8608_tracks,
)

NAME = "identification_without_road"
TRUTH = REFERENCE_CAR
CORNERS = ("FL", "FR", "RL", "RR")
CHANNELS = (
    ("heave_acceleration", "roll_acceleration", "pitch_acceleration")
    + tuple(f"suspension_deflection_{c}" for c in CORNERS)
    + tuple(f"unsprung_acceleration_{c}" for c in CORNERS)
)
UNITS = ("m/s^2", "rad/s^2", "rad/s^2") + ("m",) * 4 + ("m/s^2",) * 4
LABELS = tuple(f"k_s_{c}" for c in CORNERS) + tuple(f"b_s_{c}" for c in CORNERS)
WHEELS = ("front_left", "front_right", "rear_left", "rear_right")
SPEED, ROAD_CLASS, NOISE = 15.0, "C", 0.05
BAND = (0.05, 2.0)  # cycles/m, for the road's error


def make_run(seed: int, *, duration: float, rate: float, road_kind: str = "white_slope"):
    """One synthetic run: `(ts, road (n, 4), measured (n, 11))`.

    `road_kind`: `"white_slope"`, ISO 8608's slope unbounded above, sampled exactly under
    each wheel (`iso8608_markov_track`); `"band_limited"`, a sum of cosines in ISO 8608's
    tabulated band 0.011–2.83 cycles/m (`iso8608_tracks`, as `bgjax.iso8608_profile`).
    The vehicle sees the road linear between samples (lsim's first-order hold). The wheel
    accelerations are the wheel rows of `ẋ = A x + B_z z0 + B_v ż0` with `ż0` the slope of
    the road's linear interpolant over the interval that starts at each sample."""
    import scipy.signal

    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    ts = np.arange(int(round(duration * rate)) + 1) * dt
    wheelbase = TRUTH["a"] + TRUTH["b"]
    s = 20.0 + SPEED * ts
    if road_kind == "white_slope":
        # Front and rear points of a track in one exact sample of its process.
        left, right = (iso8608_markov_track(rng, ROAD_CLASS, np.concatenate([s, s - wheelbase]))
                       for _ in range(2))  # fmt: skip
        n = s.size
        road = np.stack([left[:n], right[:n], left[n:], right[n:]], axis=1)
    elif road_kind == "band_limited":
        profile = iso8608_tracks(rng, ROAD_CLASS)
        road = np.stack([profile(s, 0), profile(s, 1), profile(s - wheelbase, 0),
                         profile(s - wheelbase, 1)], axis=1)  # fmt: skip
    else:
        raise ValueError(f"road_kind must be 'white_slope' or 'band_limited', got {road_kind!r}")
    road = road - road[0].mean() + rng.uniform(0.01, 0.02)  # the car meets it at rest
    a, b_z, b_v, c = full_car_state_space(TRUTH)
    # lsim of x̃ = x − B_v z0, driven by z0 alone (linear interpolation exact); its output
    # x = x̃ + B_v z0.
    system = scipy.signal.StateSpace(a, b_z + a @ b_v, np.eye(14), b_v)
    _, x, _ = scipy.signal.lsim(system, road, ts, X0=-b_v @ road[0])
    slope = np.diff(road, axis=0) / dt
    slope = np.concatenate([slope, slope[-1:]], axis=0)
    xdot = x @ a.T + road @ b_z.T + slope @ b_v.T
    clean = np.concatenate([x @ c.T, xdot[:, 10:14]], axis=1)
    measured = clean + NOISE * clean.std(axis=0) * rng.normal(size=clean.shape)
    return ts, road, measured


def road_free_run(ts, measured, name):
    import jax.numpy as jnp

    import bgjax

    return bgjax.RideRun(None, jnp.asarray(measured), CHANNELS, UNITS, name=name,
                         time=jnp.asarray(ts), speed=SPEED)  # fmt: skip


def measured_road_run(ts, road, measured, name):
    import jax.numpy as jnp

    import bgjax

    slope = np.diff(road, axis=0) / np.diff(ts)[:, None]
    inputs = bgjax.WheelInputs(
        ts=jnp.asarray(ts), elevation=jnp.asarray(road),
        elevation_rate=jnp.asarray(np.concatenate([slope, slope[-1:]], axis=0)),
        jump_ts=jnp.zeros(0), wheel_names=WHEELS,
    )  # fmt: skip
    return bgjax.RideRun(inputs, jnp.asarray(measured), CHANNELS, UNITS, name=name)


def truth_vector() -> np.ndarray:
    return np.concatenate([TRUTH["k_s"], TRUTH["b_s"]])


def start_car(seed: int):
    """The truth with `k_s`, `b_s` times `1 ± U(0.2, 0.4)`, a random sign each."""
    import equinox as eqx
    import jax.numpy as jnp

    import bgjax

    rng = np.random.default_rng(10_000 + seed)
    truth = truth_vector()
    p0 = truth * (1 + rng.choice([-1.0, 1.0], truth.size) * rng.uniform(0.2, 0.4, truth.size))
    return eqx.tree_at(lambda c: (c.k_s, c.b_s), bgjax.FullCar(**TRUTH),
                       (jnp.asarray(p0[:4]), jnp.asarray(p0[4:])))  # fmt: skip


def generator_check(duration: float, rate: float) -> float:
    """The generator's clean channels against `bgjax.simulate` on the same road from rest:
    the largest difference relative to each channel's RMS (noise-free)."""
    import jax.numpy as jnp

    import bgjax

    global NOISE
    saved, NOISE = NOISE, 0.0
    try:
        ts, road, clean = make_run(0, duration=duration, rate=rate)
    finally:
        NOISE = saved
    run = measured_road_run(ts, road, clean, "check")
    out = bgjax.simulate(bgjax.FullCar(**TRUTH), run.road, outputs=CHANNELS,
                         initial_state=jnp.zeros(14)).outputs  # fmt: skip
    rms = np.sqrt(np.mean(clean**2, axis=0))
    return float(np.max(np.abs(np.asarray(out) - clean) / rms))


def band_rms(x: np.ndarray, spacing: float, band=BAND) -> np.ndarray:
    """RMS of each column of `x` (samples `spacing` m apart) in the band, by FFT."""
    x = x - x.mean(axis=0)
    spectrum = np.fft.rfft(x, axis=0)
    n = np.fft.rfftfreq(x.shape[0], spacing)
    keep = (n >= band[0]) & (n <= band[1])
    filtered = np.fft.irfft(np.where(keep[:, None], spectrum, 0.0), n=x.shape[0], axis=0)
    return np.sqrt(np.mean(filtered**2, axis=0))


def study(seeds, *, duration: float, rate: float, with_road: bool = True, progress=None,
          free=("k_s", "b_s"), road_kind: str = "white_slope", road_band=None):  # fmt: skip
    """Fit every seed both ways; per route arrays of estimates, stds and timings, plus the
    road-free fits' road classes and road errors."""
    import bgjax

    out = {"free": [], "given": []}
    options = {} if road_band is None else {"road_band": road_band}
    # Times from the second run on: the first compiles the programs the others reuse.
    for seed in seeds:
        ts, road, measured = make_run(seed, duration=duration, rate=rate, road_kind=road_kind)
        start = start_car(seed)
        t = time.perf_counter()
        res = bgjax.fit(start, road_free_run(ts, measured, f"run{seed}"), free=list(free),
                        **options)  # fmt: skip
        seconds = time.perf_counter() - t
        est = res.road_estimates[0]
        out.setdefault("first_estimate", est)
        spacing = SPEED / rate
        error = band_rms(est.road - road, spacing)
        out["free"].append({
            "estimate": res.estimate, "std": res.std, "converged": res.converged,
            "seconds": seconds, "road_class": est.road_class,
            "roughness": est.roughness, "roughness_interval": (est.roughness_lower,
                                                               est.roughness_upper),
            "road_error_rms": error, "road_rms": band_rms(road, spacing),
            "road_std": est.road_std[0], "steps": res.n_steps,
        })  # fmt: skip
        if with_road:
            t = time.perf_counter()
            given = bgjax.fit(start, measured_road_run(ts, road, measured, f"run{seed}"),
                              free=list(free))  # fmt: skip
            out["given"].append({"estimate": given.estimate, "std": given.std,
                                 "converged": given.converged,
                                 "seconds": time.perf_counter() - t})  # fmt: skip
        if progress is not None:
            progress(seed, out)
    return out


def per_iteration_ratio(seed: int, *, duration: float, rate: float, rounds: int = 5) -> dict:
    """Seconds per iteration of the two routes on the same run, in alternating rounds (each
    fit compiled already): a road-free iteration is one Fisher-scoring step (the likelihood,
    its gradient and the Fisher information from one forward-mode pass through the filter),
    a measured-road one a residual and its Jacobian (Levenberg–Marquardt). Per fit, the time
    between its first and last progress calls over the iterations between them."""
    import statistics

    import bgjax

    ts, road, measured = make_run(seed, duration=duration, rate=rate)
    start = start_car(seed)
    runs = {"free": road_free_run(ts, measured, "run"),
            "given": measured_road_run(ts, road, measured, "run")}  # fmt: skip

    def per_iteration(route):
        steps = []
        bgjax.fit(start, runs[route], free=["k_s", "b_s"],
                  progress=lambda n, loss: steps.append(time.perf_counter()))  # fmt: skip
        return (steps[-1] - steps[0]) / max(len(steps) - 1, 1)

    per_iteration("free"), per_iteration("given")  # compile
    free, given, ratios = [], [], []
    for i in range(rounds):
        order = ("free", "given") if i % 2 == 0 else ("given", "free")
        times = {route: per_iteration(route) for route in order}
        free.append(times["free"])
        given.append(times["given"])
        ratios.append(times["free"] / times["given"])
    return {"rounds": rounds, "road_free_s": statistics.median(free),
            "road_given_s": statistics.median(given), "ratio": statistics.median(ratios),
            "ratio_min": min(ratios), "ratio_max": max(ratios)}  # fmt: skip


def summarise(rows: list) -> dict:
    z95 = 1.959963984540054
    est = np.array([r["estimate"] for r in rows])
    truth = truth_vector()[: est.shape[1]]
    std = np.array([r["std"] for r in rows])
    err = np.abs(est / truth - 1)
    cover = np.abs(est - truth) <= z95 * std
    seconds = [r["seconds"] for r in rows]
    return {
        "runs": len(rows),
        "converged": int(sum(bool(r["converged"]) for r in rows)),
        "per_parameter": {
            label: {
                "max_error": float(err[:, j].max()),
                "median_error": float(np.median(err[:, j])),
                "coverage": float(cover[:, j].mean()),
            }
            for j, label in enumerate(LABELS[: est.shape[1]])
        },  # fmt: skip
        "max_error": float(err.max()),
        "median_error": float(np.median(err)),
        "coverage": float(cover.mean()),
        "median_seconds": float(np.median(seconds[1:] if len(seconds) > 1 else seconds)),
    }


def _plot(rows: list, ts, road, est):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    window = (ts >= 10.0) & (ts <= 13.0)
    ax = axes[0]
    ax.fill_between(ts[window], (est.road - 1.96 * est.road_std)[window, 0],
                    (est.road + 1.96 * est.road_std)[window, 0], color="C0", alpha=0.2,
                    label="95 % band")  # fmt: skip
    ax.plot(ts[window], est.road[window, 0], "C0", label="smoothed (no road measured)")
    ax.plot(ts[window], (road - road.mean(axis=0))[window, 0], "k--", lw=1, label="true road")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("road under the front-left wheel [m]")
    ax.legend(fontsize=8)
    est = np.array([r["estimate"] for r in rows])
    z = (est - truth_vector()[: est.shape[1]]) / np.array([r["std"] for r in rows])
    ax = axes[1]
    for j in range(z.shape[1]):
        ax.plot(np.full(z.shape[0], j), z[:, j], ".", color="C0" if j < 4 else "C1")
    ax.axhspan(-1.96, 1.96, color="0.9", zorder=0)
    ax.set_xticks(range(z.shape[1]), LABELS[: z.shape[1]], rotation=45, fontsize=8)
    ax.set_ylabel("(estimate − truth) / std")
    ax.set_title("road-free fits: z-scores; the band is the 95 % interval", fontsize=9)
    fig.tight_layout()
    return figure_png(fig)


def _report_progress(seed, out) -> None:
    row = out["free"][-1]
    print(f"run {seed}: road-free fit {row['seconds']:.1f} s, class {row['road_class']}",
          file=sys.stderr, flush=True)  # fmt: skip


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run the study and write `identification_without_road.json`, `.md` and `.png`."""
    import jax

    jax.config.update("jax_enable_x64", True)

    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md", out / f"{NAME}.png"]
    refuse_existing(names, force)
    if quick:
        results = {"quick": True, "generator_check": generator_check(4.0, 50.0),
                   "fits": {"status": "skipped"}}  # fmt: skip
        table = (
            "# Identification without a measured road (quick: generator check only)\n\n"
            f"- generator against bgjax.simulate on its road, largest difference over each "
            f"channel's RMS: {results['generator_check']:.2e}\n- fits: SKIP (quick)\n"
        )
        write_outputs(names[:2], [json.dumps(results, indent=2), table], force=force)
        print(table)
        results["files"] = [str(n) for n in names[:2]]
        return results
    n_runs, duration, rate = 30, 30.0, 200.0
    n_misspecified = 5
    t = time.perf_counter()
    with quick_compilation(quick):
        fits = study(range(n_runs), duration=duration, rate=rate, progress=_report_progress)
        iteration = per_iteration_ratio(0, duration=duration, rate=rate)
        # The same car on roads synthesised in ISO 8608's band only (no content above 2.83
        # cycles/m, which 200 Hz at 15 m/s resolves up to 6.67): the default road model, and
        # the model given that upper edge.
        seeds = range(100, 100 + n_misspecified)
        band_limited = {
            "default model": study(seeds, duration=duration, rate=rate, with_road=False,
                                   road_kind="band_limited"),
            "road_band=(0.011, 2.83)": study(seeds, duration=duration, rate=rate,
                                             with_road=False, road_kind="band_limited",
                                             road_band=(0.011, 2.83)),
        }  # fmt: skip
    seconds = time.perf_counter() - t
    free, given = summarise(fits["free"]), summarise(fits["given"])
    classes = [r["road_class"] for r in fits["free"]]
    road_error = np.array([r["road_error_rms"] for r in fits["free"]])
    road_rms = np.array([r["road_rms"] for r in fits["free"]])
    # Each seed's two fits run one after the other: the ratio per seed, from the second on.
    ratios = [a["seconds"] / b["seconds"] for a, b in zip(fits["free"][1:], fits["given"][1:])]
    fit_ratio = float(np.median(ratios))
    targets = {
        "k_s, b_s within 1 % (road-free)": free["max_error"] <= 0.01,
        "coverage >= 85 % (road-free)": free["coverage"] >= 0.85,
        "road class right in every run": all(c == ROAD_CLASS for c in classes),
        "road-free fit <= 5x the measured-road fit": fit_ratio <= 5.0,
    }
    results = {
        "quick": quick, "runs": n_runs, "duration_s": duration, "rate_hz": rate,
        "speed_m_s": SPEED, "road_class": ROAD_CLASS, "noise": NOISE, "seconds": seconds,
        "road_free": free, "road_given": given, "road_classes": classes,
        "road_error_rms_m": {"median": float(np.median(road_error)),
                             "max": float(road_error.max()),
                             "true_road_rms_median": float(np.median(road_rms)),
                             "band_cycles_per_m": list(BAND)},
        "fit_time_ratio": fit_ratio, "fit_time_ratio_range": [min(ratios), max(ratios)],
        "per_iteration": iteration, "targets": targets,
        "band_limited_roads": {
            name: {**summarise(f["free"]),
                   "roughness_over_truth": [r["roughness"] / ISO8608_ROUGHNESS[ROAD_CLASS]
                                            for r in f["free"]],
                   "road_classes": [r["road_class"] for r in f["free"]]}
            for name, f in band_limited.items()},
    }  # fmt: skip
    lines = [
        f"# Identification without a measured road ({'quick' if quick else 'full'}: {n_runs} "
        f"runs of {duration:g} s at {rate:g} Hz, {seconds:.0f} s)",
        "",
        "| parameter | max error (road-free) | median | coverage | max error (road given) "
        "| coverage |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label in free["per_parameter"]:
        p, q = free["per_parameter"][label], given["per_parameter"][label]
        lines.append(
            f"| {label} | {100 * p['max_error']:.2f} % | {100 * p['median_error']:.2f} % | "
            f"{100 * p['coverage']:.0f} % | {100 * q['max_error']:.2f} % | "
            f"{100 * q['coverage']:.0f} % |"
        )
    lines += [
        f"| all | {100 * free['max_error']:.2f} % | {100 * free['median_error']:.2f} % | "
        f"{100 * free['coverage']:.1f} % | {100 * given['max_error']:.2f} % | "
        f"{100 * given['coverage']:.1f} % |",
        "",
        f"- road classes found: {''.join(classes)} (truth {ROAD_CLASS})",
        f"- smoothed road error, RMS in {BAND[0]}–{BAND[1]} cycles/m: median "
        f"{1e3 * np.median(road_error):.2f} mm, max {1e3 * road_error.max():.2f} mm (true "
        f"road's RMS in the band: median {1e3 * np.median(road_rms):.2f} mm)",
        f"- time per fit: road-free {free['median_seconds']:.2f} s, road given "
        f"{given['median_seconds']:.2f} s (medians from the second run on); per run, "
        f"road-free over road given: median {fit_ratio:.2f}× (runs {min(ratios):.2f}–"
        f"{max(ratios):.2f}×)",
        f"- per iteration (likelihood + gradient against residual + Jacobian, "
        f"{iteration['rounds']} alternating rounds on run 0): {1e3 * iteration['road_free_s']:.1f}"
        f" ms against {1e3 * iteration['road_given_s']:.1f} ms, {iteration['ratio']:.2f}× "
        f"(rounds {iteration['ratio_min']:.2f}–{iteration['ratio_max']:.2f})",
        "",
        f"Roads synthesised in ISO 8608's band only (0.011–2.83 cycles/m, {n_misspecified} "
        "runs, road-free fits; no targets):",
        "",
        "| road model | max error | median | coverage | G_d / truth | classes |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for name, r in results["band_limited_roads"].items():
        ratio = np.array(r["roughness_over_truth"])
        lines.append(
            f"| {name} | {100 * r['max_error']:.2f} % | {100 * r['median_error']:.2f} % | "
            f"{100 * r['coverage']:.0f} % | {ratio.min():.2f}–{ratio.max():.2f} | "
            f"{''.join(r['road_classes'])} |"
        )
    lines.append("")
    lines += [f"- {k}: {pass_fail(v)}" for k, v in targets.items()] + [""]
    table = "\n".join(lines)
    ts, road, _ = make_run(0, duration=duration, rate=rate)
    png = _plot(fits["free"], ts, road - road.mean(axis=0), fits["first_estimate"])
    write_outputs(names, [json.dumps(results, indent=2, default=float), table, png], force=force)
    print(table)
    results["files"] = [str(n) for n in names]
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__))
