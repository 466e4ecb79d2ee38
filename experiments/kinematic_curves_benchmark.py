"""Kinematic-curves benchmark: `kinematic_curves` against a numpy/scipy route, both suspensions.

One run computes, for the swing axle and the double wishbone over 101 wheel-travel points,
the curves of `bgjax.kinematic_curves` (damper length, motion ratio, camber, camber gain,
track change, instant centre, roll-centre height, wheel rate) two ways:

- bgjax: one call of `kinematic_curves(..., as_dataset=False)` with concrete inputs, the way
  a user calls it (its compiled program solves every pose at once in a `jax.vmap` and reads
  the rates off `A_m`; the call includes its argument checks and the reachability check that
  raises for an unreachable point);
- the numpy/scipy route written here: per point, `scipy.optimize.fsolve` on the position
  closure (the arm's height equation for the swing axle, the 4-bar closure for the double
  wishbone, each started from the previous point's solution), the rates by central finite
  differences of two more solved poses, the instant centre by intersecting the link lines
  and the roll centre by following the line from the contact patch through it.

The speed-up is measured in alternating rounds (`experiments._common.paired_speedup`: one
numpy run and a block of bgjax runs as long, each block after an untimed warm-up call; the
median of the rounds' ratios, with its range), so that a machine whose load drifts moves both
sides of each ratio alike. Beside it: the first call (trace, compile, run), a call returning
the `xarray.Dataset`, and the compiled program alone inside a user's `jax.jit`; and the largest
difference between the two routes per variable (the finite differences' error, ~1e-7, bounds
the rates').

Outputs: `kinematic_curves_benchmark.json` and `kinematic_curves_benchmark.md`, with a
PASS/FAIL row per target (speed-up ≥ 50 for each suspension).

`--quick` proves the script runs: 21 travel points, 3 rounds, compiled with most XLA
optimisations off; its timings are not representative.

Run: `python -m experiments.kinematic_curves_benchmark [--quick] [--out DIR] [--force]`.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from experiments._common import (
    check_finite,
    default_out_dir,
    median_time,
    paired_speedup,
    pass_fail,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)

__all__ = ["CurvesConfig", "main", "numpy_double_wishbone_curves", "numpy_swing_axle_curves",
           "run_benchmark"]  # fmt: skip

NAME = "kinematic_curves_benchmark"

# Geometries [m, rad]; chassis points (y, z) from the vehicle's centre plane y = 0.
SWING_AXLE = dict(r1=0.25, r2=0.20, r4=0.40)
SWING_AXLE_POINTS = dict(L=(0.5, 0.45), E=(0.3, 0.0))
DOUBLE_WISHBONE = dict(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.304, rho4=-1.736)
DOUBLE_WISHBONE_POINTS = dict(J=(0.42, 0.30), L=(0.55, 0.45), E=(0.3, 0.0))
WHEEL_RADIUS = 0.3  # [m]
SPRING_RATE = 3e4  # [N/m]

#: The curves both routes compute, in this order.
VARIABLES = (
    "damper_length", "motion_ratio", "camber", "camber_gain", "track_change",
    "instant_centre_y", "instant_centre_z", "roll_centre_height", "wheel_rate",
)  # fmt: skip

SPEEDUP_TARGET = 50.0


@dataclass(frozen=True)
class CurvesConfig:
    """What one run computes and how often it times it.

    - `n_travel`: travel points per curve, evenly over `travel_range` (wheel-point heights [m],
      the design height 0 inside).
    - `pairs`: alternating rounds of the speed-up.
    - `repeats`: timed calls for the informational timings (dataset, inside jit).
    - `fd_step`: the numpy route's finite-difference step [m].
    - `time_inside_jit`: also compile and time the curves inside a user's `jax.jit` (the
      traced path; quick runs leave it out, its compilation would double theirs).
    """

    n_travel: int = 101
    travel_range: tuple[float, float] = (-0.15, 0.15)
    pairs: int = 11
    repeats: int = 30
    fd_step: float = 1e-6
    time_inside_jit: bool = True

    @classmethod
    def quick(cls) -> CurvesConfig:
        """21 points, 3 rounds, few repeats, no traced path: every eager path exercised."""
        return cls(n_travel=21, pairs=3, repeats=3, time_inside_jit=False)


# --------------------------------------------------------------------------------------------
# The numpy / scipy route


def _unit(t):
    return np.array([np.cos(t), np.sin(t)])


def _fsolve(fn, guess, args):
    import scipy.optimize

    x, _, status, message = scipy.optimize.fsolve(fn, guess, args=args, xtol=1e-12,
                                                  full_output=True)  # fmt: skip
    if status != 1 and np.max(np.abs(fn(x, *args))) > 1e-10:
        raise RuntimeError(f"fsolve failed: {message}")
    return x


def _curve_point(W, carrier, damper, rates, design, ic, arm, wheel_radius, spring_rate):
    """The curves at one point from the solved positions (the same for both suspensions)."""
    W_d, carrier_d = design
    turn = carrier - carrier_d
    c, s = np.cos(turn), np.sin(turn)
    # The patch is a point of the carrier: the design patch, below W, moved with it.
    patch = W + np.array([[c, -s], [s, c]]) @ np.array([0.0, -wheel_radius])
    patch_d = W_d - np.array([0.0, wheel_radius])
    direction = arm if ic is None else ic - patch
    lam = -patch[0] / direction[0]  # to the centre plane y = 0
    motion_ratio, carrier_rate = rates
    return (damper, motion_ratio, -turn, -carrier_rate, patch[0] - patch_d[0],
            np.nan if ic is None else ic[0], np.nan if ic is None else ic[1],
            lam * direction[1], spring_rate * motion_ratio**2)  # fmt: skip


def numpy_swing_axle_curves(g: dict, L, E, travel, *, wheel_radius: float, spring_rate: float,
                            design: float = 0.0, h: float = 1e-6) -> np.ndarray:  # fmt: skip
    """The curves `(n, len(VARIABLES))` by fsolve per point and finite differences."""
    L, E = np.asarray(L, float), np.asarray(E, float)

    def closure(b, t):
        return [E[1] + g["r4"] * np.sin(b[0]) - t]

    def pose(t, guess):
        b5 = _fsolve(closure, [guess], (t,))[0]
        D = E + g["r1"] * _unit(b5)
        return b5, E + g["r4"] * _unit(b5), np.linalg.norm(D - L)

    b5_d, G_d, _ = pose(design, 0.0)
    rows, guess = [], b5_d
    for t in travel:
        b5, G, length = pose(t, guess)
        b5_p, _, length_p = pose(t + h, b5)
        b5_m, _, length_m = pose(t - h, b5)
        rates = ((length_p - length_m) / (2 * h), (b5_p - b5_m) / (2 * h))
        rows.append(_curve_point(G, b5, length, rates, (G_d, b5_d), E, None, wheel_radius,
                                 spring_rate))  # fmt: skip
        guess = b5
    return np.array(rows)


def numpy_double_wishbone_curves(g: dict, J, L, E, travel, *, wheel_radius: float,
                                 spring_rate: float, design: float = 0.0,
                                 h: float = 1e-6) -> np.ndarray:  # fmt: skip
    """The curves `(n, len(VARIABLES))` by fsolve per point and finite differences."""
    J, L, E = (np.asarray(p, float) for p in (J, L, E))

    def closure(a, t):
        b5, b7, b8 = a
        G = E + g["r4"] * _unit(b5)
        loop = G + g["r8"] * _unit(b8) - J - g["r5"] * _unit(b7)
        return [loop[0], loop[1], G[1] + g["r7"] * np.sin(b8 + g["rho4"]) - t]

    def pose(t, guess):
        a = _fsolve(closure, guess, (t,))
        G, B = E + g["r4"] * _unit(a[0]), J + g["r5"] * _unit(a[1])
        R = G + g["r7"] * _unit(a[2] + g["rho4"])
        return a, G, B, R, np.linalg.norm(E + g["r1"] * _unit(a[0]) - L)

    a_d, _, _, R_d, _ = pose(design, [0.0, 0.0, np.pi / 2])
    rows, guess = [], a_d
    for t in travel:
        a, G, B, R, length = pose(t, guess)
        a_p, *_, length_p = pose(t + h, a)
        a_m, *_, length_m = pose(t - h, a)
        rates = ((length_p - length_m) / (2 * h), (a_p[2] - a_m[2]) / (2 * h))
        # Instant centre: E + s (G − E) = J + q (B − J); none if the arms are parallel.
        m = np.column_stack([G - E, -(B - J)])
        if abs(np.linalg.det(m)) < 1e-9 * np.linalg.norm(G - E) * np.linalg.norm(B - J):
            ic = None
        else:
            ic = E + np.linalg.solve(m, J - E)[0] * (G - E)
        rows.append(_curve_point(R, a[2], length, rates, (R_d, a_d[2]), ic, G - E,
                                 wheel_radius, spring_rate))  # fmt: skip
        guess = a
    return np.array(rows)


# --------------------------------------------------------------------------------------------
# The benchmark


def _cases(config: CurvesConfig):
    from bgjax import DoubleWishbone, SwingAxle

    travel = np.linspace(*config.travel_range, config.n_travel)
    common = dict(wheel_radius=WHEEL_RADIUS, spring_rate=SPRING_RATE)
    return {
        "swing_axle": dict(
            label="swing axle", mechanism=SwingAxle(**SWING_AXLE), points=SWING_AXLE_POINTS,
            travel=travel, common=common,
            numpy=lambda: numpy_swing_axle_curves(SWING_AXLE, **SWING_AXLE_POINTS,
                                                  travel=travel, h=config.fd_step, **common),
        ),
        "double_wishbone": dict(
            label="double wishbone", mechanism=DoubleWishbone(**DOUBLE_WISHBONE),
            points=DOUBLE_WISHBONE_POINTS, travel=travel, common=common,
            numpy=lambda: numpy_double_wishbone_curves(
                DOUBLE_WISHBONE, **DOUBLE_WISHBONE_POINTS, travel=travel, h=config.fd_step,
                **common),
        ),
    }  # fmt: skip


def _measure(case: dict, config: CurvesConfig) -> dict:
    import jax

    from bgjax import kinematic_curves

    mechanism, points, travel, common = (case[k] for k in ("mechanism", "points", "travel",
                                                           "common"))  # fmt: skip

    def bgjax_dict():
        out = kinematic_curves(mechanism, travel=travel, **points, **common, as_dataset=False)
        return jax.block_until_ready(out)

    start = time.perf_counter()
    curves = bgjax_dict()
    first_call = time.perf_counter() - start
    reference = case["numpy"]()
    differences = {}
    for i, name in enumerate(VARIABLES):
        got, want = np.asarray(curves[name]), reference[:, i]
        both = np.isfinite(got) & np.isfinite(want)
        if not np.array_equal(np.isfinite(got), np.isfinite(want)):
            raise RuntimeError(f"{case['label']}: {name} is finite at different points")
        differences[name] = float(np.max(np.abs(got[both] - want[both]), initial=0.0))

    paired = paired_speedup(bgjax_dict, case["numpy"], config.pairs)
    dataset_s = median_time(
        lambda: kinematic_curves(mechanism, travel=travel, **points, **common), config.repeats
    )[0]
    jit_s = None
    if config.time_inside_jit:
        inside_jit = jax.jit(lambda t: kinematic_curves(mechanism, travel=t, **points, **common,
                                                        as_dataset=False))  # fmt: skip
        jax.block_until_ready(inside_jit(travel))
        jit_s = median_time(lambda: inside_jit(travel), config.repeats)[0]
    return {
        "label": case["label"],
        "n_travel": int(len(travel)),
        "first_call_s": first_call,
        "bgjax_s": paired["fast_s"],
        "numpy_s": paired["slow_s"],
        "speedup": paired["speedup"],
        "paired": paired,
        "dataset_call_s": dataset_s,
        "inside_user_jit_s": jit_s,
        "max_abs_difference": differences,
    }


def run_benchmark(config: CurvesConfig, *, progress: Callable[[str], None] = print) -> dict:
    """Both suspensions, each timed and compared as the module's docstring says."""
    from experiments.benchmark import device_info

    results = {"config": asdict(config), "device": device_info(), "mechanisms": {}}
    for key, case in _cases(config).items():
        progress(f"{case['label']}: {config.n_travel} travel points")
        results["mechanisms"][key] = _measure(case, config)
    results["targets"] = [
        dict(key=f"{key}_speedup", target=f"{m['label']}: speed-up over the numpy/scipy route "
             f">= {SPEEDUP_TARGET:g} ({m['n_travel']} points, alternating rounds)",
             threshold=SPEEDUP_TARGET, measured=m["speedup"],
             status=pass_fail(m["speedup"] >= SPEEDUP_TARGET))
        for key, m in results["mechanisms"].items()
    ]  # fmt: skip
    return results


# --------------------------------------------------------------------------------------------
# Output


def _ms(seconds: float | None) -> str:
    return "—" if seconds is None else f"{1e3 * seconds:.3g}"


def markdown_table(results: dict) -> str:
    """The results as Markdown: one row per suspension, the agreement, the targets."""
    dev = results["device"]
    load = (dev["load_average_1_5_15_min"] or [None])[0]
    lines = [
        "# bgjax kinematic-curves benchmark",
        "",
        "`kinematic_curves(..., as_dataset=False)` against fsolve per point with finite "
        "differences (numpy/scipy), float64, one process."
        + (" **Quick mode: not representative.**" if results.get("quick") else ""),
        "",
        f"Machine: {dev['cpu_model']}, {dev['cpu_usable']} usable of {dev['cpu_count']} CPU "
        f"cores (load average {'—' if load is None else f'{load:.2f}'} at the start); JAX "
        f"{dev['versions']['jax']}, devices {', '.join(dev['jax_devices'])}.",
        "",
        "| suspension | points | bgjax [ms] | numpy/scipy [ms] | speed-up (median) | range "
        "| first call [s] | Dataset call [ms] | inside a user's jit [ms] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m in results["mechanisms"].values():
        p = m["paired"]
        lines.append(
            f"| {m['label']} | {m['n_travel']} | {1e3 * m['bgjax_s']:.3g} "
            f"| {1e3 * m['numpy_s']:.3g} | {m['speedup']:.3g} "
            f"| {p['ratio_min']:.3g}–{p['ratio_max']:.3g} | {m['first_call_s']:.3g} "
            f"| {1e3 * m['dataset_call_s']:.3g} | {_ms(m['inside_user_jit_s'])} |"
        )
    pairs = next(iter(results["mechanisms"].values()))["paired"]
    lines += [
        "",
        f"Speed-up: {pairs['pairs']} alternating rounds of one numpy/scipy run and a block of "
        "bgjax calls as long, each after an untimed warm-up call; the median of the rounds' "
        "ratios and their range.",
        "",
        "Largest difference between the two routes (the numpy route's finite differences "
        "bound the rates' agreement):",
        "",
        "| variable | " + " | ".join(m["label"] for m in results["mechanisms"].values()) + " |",
        "|---|" + "---:|" * len(results["mechanisms"]),
    ]
    for name in VARIABLES:
        cells = " | ".join(f"{m['max_abs_difference'][name]:.1e}"
                           for m in results["mechanisms"].values())  # fmt: skip
        lines.append(f"| {name} | {cells} |")
    lines += ["", "| target | measured | status |", "|---|---:|---|"]
    for t in results["targets"]:
        lines.append(f"| {t['target']} | {t['measured']:.3g} | {t['status']} |")
    return "\n".join(lines) + "\n"


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run the benchmark and write `kinematic_curves_benchmark.json` and `.md`.

    **Arguments:**

    - `quick`: 21 travel points, 3 rounds, compiled with most XLA optimisations off
      (`experiments._common.quick_compilation`); the timings are not representative.
    - `out_dir`: output folder; default a new timestamped folder under
      `out/kinematic_curves_benchmark/`. Existing result files are never replaced unless
      `force=True`.
    - `force`: allow replacing the result files in `out_dir`.

    **Returns:** the results dict, with `"files"` naming the files written.

    Enables float64 in JAX (the benchmark is defined in float64).
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = (out / f"{NAME}.json", out / f"{NAME}.md")
    refuse_existing(names, force)
    config = CurvesConfig.quick() if quick else CurvesConfig()
    with quick_compilation(quick):
        results = run_benchmark(config, progress=lambda s: print(f"[{NAME}] {s}", flush=True))
    results["quick"] = quick
    check_finite(results, label=f"{NAME} result ")
    table = markdown_table(results)
    texts = (json.dumps(results, indent=2, allow_nan=False) + "\n", table)
    files = write_outputs(names, texts, force=force)
    print(table)
    print(f"written: {names[0]} and {names[1]}")
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="21 travel points, 3 rounds"))
