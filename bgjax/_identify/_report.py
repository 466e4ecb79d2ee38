"""Fit reports: the table, the JSON record and the plots, written atomically."""

import json
import math
import os
from pathlib import Path

import numpy as np

from .._io import replacing_folder
from ._uncertainty import WHITENESS_LEVEL

__all__ = ["format_table", "write_fit_report"]


def _unit(label: str, units: dict) -> str:
    return units.get(label.split("[")[0].split(".")[-1], "")


def format_table(result, units: dict, truth: dict | None = None) -> str:
    """Parameter, start, fitted, 95 % interval, unit (and the truth, when known); then what
    the fit assumed (channels, weights, window, initial states, intervals) and how white the
    residuals it left are."""
    head = (
        ["parameter", "start", "fitted", "95% interval"] + (["truth"] if truth else []) + ["unit"]
    )
    rows = []
    for i, name in enumerate(result.labels):
        lo, hi = result.lower[i], result.upper[i]
        interval = (
            "not identifiable" if not math.isfinite(result.std[i]) else (f"[{lo:.5g}, {hi:.5g}]")
        )
        row = [name, f"{result.start[i]:.5g}", f"{result.estimate[i]:.5g}", interval]
        if truth:
            row.append(f"{truth[name]:.5g}" if name in truth else "")
        rows.append(row + [_unit(name, units)])
    lines = _columns(head, rows)
    method = result.covariance_method
    lines += ["", f"intervals: {_INTERVALS.get(method, method)}"]
    for i, run in enumerate(result.run_names):
        lines += ["", f"run {run}:"]
        if result.road == "estimated":
            e = result.road_estimates[i]
            lines.append(
                f"  road (estimated, not measured): ISO 8608 class {e.road_class} "
                f"(95 %: {e.road_class_range[0]}–{e.road_class_range[1]}), G_d(n0) "
                f"{e.roughness:.3g} m³ ({e.roughness_lower:.3g}–{e.roughness_upper:.3g}), IRI "
                + ", ".join(f"{w} {v:.2f}" for w, v in zip(e.iri_wheels, e.iri))
                + " m/km"
            )
        channels = result.channels[i]
        w = [result.weights.get(c, 1.0) for c in channels]
        weights = (
            f"{', '.join(channels)} (each over its RMS, equal weights)"
            if all(x == 1.0 for x in w)
            else ", ".join(f"{c} × {x:g}" for c, x in zip(channels, w)) + " (each over its RMS)"
        )
        window = (
            f"from {result.warmup[i]:g} s (warm-up left out)"
            if result.warmup[i]
            else ("the whole record")
        )
        band = (
            ""
            if result.band is None
            else (f", residual spectrum in {result.band[0]:g}–{result.band[1]:g} Hz")
        )
        if result.road == "estimated":
            noise = ", ".join(
                f"{c} {result.noise_std[c]['std']:.3g}" for c in channels if c in result.noise_std
            )
            lines.append(
                f"  likelihood: {', '.join(channels)}, each with its own white-noise level, "
                f"estimated (std: {noise}); {window}"
            )
        else:
            lines.append(f"  loss: {weights}; {window}{band}")
        x0 = result.initial_states[i]
        method = result.initial_state_method[i]
        if x0 is None:
            lines.append(f"  initial state: {method} (solved by the simulation)")
        else:
            state = ", ".join(f"{n} = {v:.4g}" for n, v in zip(result.state_names, x0))
            lines.append(f"  initial state ({method}): {state}")
        white = result.whiteness[i]
        if white:
            lines.append("  residual whiteness (lag-1 autocorrelation, Ljung–Box p):")
            lines += [
                "    " + x
                for x in _columns(
                    ["channel", "lag-1", "p", ""],
                    [
                        [
                            c,
                            f"{w['lag1_autocorrelation']:.3f}",
                            f"{w['ljung_box_p']:.3g}",
                            "" if not w["ljung_box_p"] < WHITENESS_LEVEL else "not white",
                        ]
                        for c, w in white.items()
                    ],
                )
            ]
    return "\n".join(lines)


_INTERVALS = {
    "hac": "robust to coloured residuals (sandwich with a Newey–West long-run covariance)",
    "classical": "classical, s² (JᵀJ)⁻¹ (right only if the residuals are white)",
    "observed information": "observed information (the log-likelihood's Hessian; the road "
    "was not measured: estimated as a latent ISO 8608 process)",
}


def _columns(head, rows) -> list[str]:
    widths = [max(len(r[j]) for r in [head] + rows) for j in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return [line(head), line(["-" * w for w in widths])] + [line(r) for r in rows]


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _record(result, units, truth, extra):
    return {
        "parameters": [
            {
                "name": n,
                "start": float(s),
                "estimate": float(e),
                "std": _finite_or_none(sd),
                "classical_std": _finite_or_none(c),
                "lower95": _finite_or_none(lo),
                "upper95": _finite_or_none(hi),
                "unit": _unit(n, units),
                **({"truth": float(truth[n])} if truth and n in truth else {}),
            }
            for n, s, e, sd, c, lo, hi in zip(
                result.labels,
                result.start,
                result.estimate,
                result.std,
                result.classical_std,
                result.lower,
                result.upper,
            )
        ],
        "correlation": np.where(np.isfinite(result.correlation), result.correlation, None).tolist(),
        "unidentifiable": result.unidentifiable,
        "converged": result.converged,
        "result": str(result.result),
        "reason": result.reason,
        "n_steps": result.n_steps,
        "loss": result.loss,
        "history": result.history,
        "intervals": result.covariance_method,
        "band_hz": None if result.band is None else list(result.band),
        "road": result.road,
        **_road_record(result),
        "runs": [
            {
                "name": name,
                "channels": list(result.channels[i]),
                "weights": {c: result.weights.get(c, 1.0) for c in result.channels[i]},
                "warmup_s": result.warmup[i],
                "initial_state_method": result.initial_state_method[i],
                "initial_state": None
                if result.initial_states[i] is None
                else dict(zip(result.state_names, (float(v) for v in result.initial_states[i]))),
                "whiteness": {
                    c: {k: _finite_or_none(v) if isinstance(v, float) else v for k, v in w.items()}
                    for c, w in result.whiteness[i].items()
                },
            }
            for i, name in enumerate(result.run_names)
        ],
        **extra,
    }


def _road_record(result) -> dict:
    """What a road-free fit estimated besides the vehicle: per run the road's roughness, class
    and IRI; per channel the sensor noise."""
    if result.road != "estimated":
        return {}
    return {
        "road_estimates": [
            {
                "run": name,
                "roughness_m3": e.roughness,
                "roughness_lower95_m3": e.roughness_lower,
                "roughness_upper95_m3": e.roughness_upper,
                "road_class": e.road_class,
                "road_class_range95": list(e.road_class_range),
                "iri_m_per_km": {w: _finite_or_none(v) for w, v in zip(e.iri_wheels, e.iri)},
                "speed_m_s": e.speed,
                "file": f"road_{name}.csv",
            }
            for name, e in zip(result.run_names, result.road_estimates)
        ],
        "noise_std": result.noise_std,
        "log_likelihood": result.log_likelihood,
    }


def _write_roads(folder: Path, result) -> None:
    """The smoothed road under each wheel, with its standard deviation, one CSV per run in the
    ride-data style (a `time` column, then `road_<wheel>` and `road_<wheel>_std` in m)."""
    for name, e in zip(result.run_names, result.road_estimates):
        columns = ["time"] + [c for w in e.wheel_names for c in (w, f"{w}_std")]
        data = np.column_stack([e.ts] + [c for i in range(len(e.wheel_names))
                                         for c in (e.road[:, i], e.road_std[:, i])])  # fmt: skip
        np.savetxt(folder / f"road_{name}.csv", data, delimiter=",", header=",".join(columns),
                   comments="", fmt="%.10g")  # fmt: skip


def _margins(fig, *, left=0.85, right=0.15, bottom=0.5, top=0.45, hspace=0.25, wspace=0.22):
    """Fixed margins in inches. `tight_layout` measures every tick label of every axes, half
    the time of a report figure of many axes, for a layout these margins give as well."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        hspace=hspace, wspace=wspace)  # fmt: skip


def _suptitle(fig, text: str, **kwargs) -> None:
    """The figure's title 0.1 inch below its top edge: at matplotlib's default height (2 % of
    the figure) a tall figure's title comes down onto its top row's titles."""
    fig.suptitle(text, y=1 - 0.1 / fig.get_size_inches()[1], va="top", **kwargs)


def _plots(folder: Path, result, runs, simulated):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for run, sim in zip(runs, simulated):
        _channels_plot(folder, run, np.asarray(sim), plt)
        t = np.asarray(run.ts)
        dt = float(t[1] - t[0])
        freqs = np.fft.rfftfreq(t.size, dt)
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for name, meas, model in zip(run.channels, np.asarray(run.measured).T, np.asarray(sim).T):
            scale = np.sqrt(np.mean(meas**2))
            spec = np.abs(np.fft.rfft((meas - model) / scale)) / np.sqrt(t.size)
            ax.semilogy(freqs[1:], spec[1:], lw=0.8, label=name)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("|residual| / channel RMS")
        ax.set_title(f"{run.name}: residual spectrum (flat = white noise left)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, which="both")
        _margins(fig, left=0.75, top=0.35)
        fig.savefig(folder / f"{run.name}_residual_spectrum.png", dpi=110)
        plt.close(fig)

    if result.road == "estimated":
        for name, e in zip(result.run_names, result.road_estimates):
            _road_plot(folder, name, e, plt)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if result.road == "estimated":  # a mean negative log-likelihood can be negative
        ax.plot(np.arange(len(result.history)), result.history, marker="o", ms=3)
        ax.set_ylabel("negative log-likelihood per value")
    else:
        ax.semilogy(np.arange(len(result.history)), result.history, marker="o", ms=3)
        ax.set_ylabel("loss ½‖r‖²")
    ax.set_xlabel("iteration")
    ax.set_title(f"convergence: {result.reason}", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    _margins(fig, left=0.8, top=0.35)
    fig.savefig(folder / "convergence.png", dpi=110)
    plt.close(fig)


_Z95 = 1.959963984540054
_SMALL_TICKS = {"xtick.labelsize": 7, "ytick.labelsize": 7, "axes.grid": True, "grid.alpha": 0.3}

# The readable windows of the channels plot: a record at 200 Hz over 20 s is a solid band at
# page width; a few seconds show each oscillation.
_WINDOW_S = 2.5


def _windows(t: np.ndarray) -> list[tuple[str, int, int]]:
    """`(title, first, stop)` sample ranges: the whole record, then (for records longer than
    three windows) a window at the start and one in the middle."""
    n = t.size
    out = [("whole record", 0, n)]
    dt = float(t[1] - t[0])
    width = int(round(_WINDOW_S / dt)) + 1
    if n > 3 * width:
        mid = n // 2 - width // 2
        out += [("start", 0, width), ("middle", mid, mid + width)]
    return out


def _road_plot(folder: Path, name: str, e, plt) -> None:
    """The estimated road under each wheel with its 95 % band, over the whole record and in
    the readable windows."""
    with plt.rc_context(_SMALL_TICKS):  # as in the channels plot
        _draw_road(folder, name, e, plt)


def _few_ticks(axes) -> None:
    """At most five ticks per axis: each tick is a handful of artists to make and draw, and
    a small panel reads as well with five."""
    from matplotlib.ticker import MaxNLocator

    for ax in axes.flat:
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.yaxis.set_major_locator(MaxNLocator(4))


def _draw_road(folder: Path, name: str, e, plt) -> None:
    t = np.asarray(e.ts)
    windows = _windows(t)
    n = len(e.wheel_names)
    fig, axes = plt.subplots(n, len(windows), figsize=(5.2 * len(windows), 2.2 * n),
                             squeeze=False, sharex="col")  # fmt: skip
    for i, wheel in enumerate(e.wheel_names):
        for col, (title, lo, hi) in enumerate(windows):
            ax = axes[i, col]
            ts, road, band = t[lo:hi], 1e3 * e.road[lo:hi, i], 1e3 * _Z95 * e.road_std[lo:hi, i]
            ax.fill_between(ts, road - band, road + band, color="C0", alpha=0.25, lw=0,
                            label="95 % band")  # fmt: skip
            ax.plot(ts, road, lw=0.8, color="C0", label="estimated road")
            if i == 0:
                ax.set_title(title, fontsize=9)
            if col == 0:
                ax.set_ylabel(f"{wheel}\n[mm]", fontsize=7)
    axes[0, 0].legend(loc="upper right", fontsize=7)
    for col in range(len(windows)):
        axes[-1, col].set_xlabel("time [s]")
    _few_ticks(axes)
    _suptitle(
        fig,
        f"{name}: road estimated from the ride data (not measured), relative to its mean; "
        f"ISO 8608 class {e.road_class}",
        fontsize=9,
    )
    _margins(fig, top=0.6, hspace=0.15)
    fig.savefig(folder / f"road_{name}.png", dpi=100)
    plt.close(fig)


def _channels_plot(folder: Path, run, sim: np.ndarray, plt) -> None:
    """Measured against fitted per channel, each with its residual below it, over the whole
    record and in windows short enough to read."""
    # The tick style from rcParams, read as each tick is made: set on each of the many axes
    # afterwards, it restyles every tick once more (a third of the figure's time).
    with plt.rc_context(_SMALL_TICKS):
        _draw_channels(folder, run, sim, plt)


def _draw_channels(folder: Path, run, sim: np.ndarray, plt) -> None:
    t = np.asarray(run.ts)
    measured = np.asarray(run.measured)
    windows = _windows(t)
    n = len(run.channels)
    fig, axes = plt.subplots(2 * n, len(windows), figsize=(5.2 * len(windows), 2.6 * n),
                             squeeze=False, sharex="col",
                             gridspec_kw={"height_ratios": [2, 1] * n})  # fmt: skip
    for j, name in enumerate(run.channels):
        unit = run.units[j]
        for col, (title, lo, hi) in enumerate(windows):
            ax, res = axes[2 * j, col], axes[2 * j + 1, col]
            ts = t[lo:hi]
            ax.plot(ts, sim[lo:hi, j], lw=1.0, color="C0", label="fitted model")
            ax.plot(ts, measured[lo:hi, j], lw=0.6, color="0.35", alpha=0.7, label="measured")
            res.plot(ts, measured[lo:hi, j] - sim[lo:hi, j], lw=0.6, color="C3")
            res.axhline(0.0, color="0.3", lw=0.5)
            if j == 0:
                ax.set_title(title, fontsize=9)
            if col == 0:
                ax.set_ylabel(f"{name}\n[{unit}]", fontsize=7)
                res.set_ylabel("residual", fontsize=7)
    axes[0, 0].legend(loc="upper right", fontsize=7)
    for col in range(len(windows)):
        axes[-1, col].set_xlabel("time [s]")
    _few_ticks(axes)
    _suptitle(fig, f"{run.name}: measured vs fitted model, and the residual")
    _margins(fig, top=0.6, hspace=0.15)
    fig.savefig(folder / f"{run.name}_channels.png", dpi=100)
    plt.close(fig)


def write_fit_report(
    out: str | os.PathLike,
    result,
    runs,
    simulated,
    *,
    units: dict,
    truth: dict | None = None,
    force: bool = False,
    extra: dict | None = None,
) -> Path:
    """Write a fit's report into the folder `out`, atomically: `result.json`, `table.txt`,
    the plots, and `vehicle.json`, the fitted vehicle as a vehicle file
    ([`bgjax.load_vehicle`][] reads it, e.g. to design from the fitted car).

    Everything goes into a fresh folder beside `out`, which then replaces it; the folder it
    replaces is moved aside under a fresh name first and removed last, so an interrupted
    write leaves the old report or the new one, never a mix. An existing `out` is kept unless
    `force` is given.

    **Arguments:** `result` (a [`bgjax.FitResult`][]), `runs` (its runs), `simulated` (the
    fitted channels per run, [`bgjax.FitResult.simulate`][]), `units` (parameter name → unit,
    e.g. `bgjax.PARAMETER_UNITS`), `truth` (optional known values, shown beside the fit),
    `force`, `extra` (more entries for `result.json`).

    **Returns:** the folder written."""
    from .._models import save_vehicle

    with replacing_folder(out, force) as tmp:
        (tmp / "result.json").write_text(
            json.dumps(_record(result, units, truth, extra or {}), indent=2) + "\n"
        )
        (tmp / "table.txt").write_text(format_table(result, units, truth) + "\n")
        save_vehicle(tmp / "vehicle.json", result.model,
                     description="fitted by bgjax.fit")  # fmt: skip
        _plots(tmp, result, runs, simulated)
        if result.road == "estimated":
            _write_roads(tmp, result)
    return Path(out)
