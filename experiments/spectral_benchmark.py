"""Spectral ride metrics: speed against `simulate`, gradient cost, and long time-domain runs.

Three measurements on the example full car (direct suspensions) at 20 m/s on an ISO 8608
class C road with independent tracks:

1. speed: one call of `spectral_ride_metrics` vmapped over a batch of vehicles (springs and
   dampers varied) against one `simulate` + `ride_metrics` of a 10 s, 1 kHz record, as
   alternating rounds (`experiments._common.paired_speedup`); reported per batch member;
2. gradient: the vmapped gradient of `comfort_wk + tyre_load_ratio_FL` with respect to the
   springs and dampers against the vmapped forward call, the same way;
3. accuracy: `ride_metrics` of independent long runs (`simulate` over `iso8608_profile`
   roads, 0.01 m spacing, the first 5 s left out as the start transient) against the
   spectral values: the mean over runs, its standard error, and the deviation in standard
   errors.

Writes `spectral_benchmark.json` and `.md`.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from experiments._common import (
    check_finite,
    default_out_dir,
    paired_speedup,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)

NAME = "spectral_benchmark"


@dataclass(frozen=True)
class Config:
    batch: int = 256
    pairs: int = 7
    runs: int = 8
    run_seconds: float = 105.0
    transient_seconds: float = 5.0
    speed: float = 20.0
    gradient: bool = True

    @classmethod
    def quick(cls) -> Config:
        # The gradient's timing and the long time-domain runs are left out (SKIP): compiling
        # them was most of the suite's time for this script; the spectral values' accuracy is
        # tested against a numpy quadrature in tests/test_spectral.py.
        return cls(batch=8, pairs=2, runs=0, run_seconds=7.0, transient_seconds=2.0,
                   gradient=False)  # fmt: skip


def run_benchmark(config: Config, progress=print) -> dict:
    import equinox as eqx
    import jax
    import numpy as np

    import bgjax

    base = bgjax.example_full_car()
    tracks = bgjax.IndependentTracks()
    keys = jax.random.split(jax.random.key(0), 2)
    k_s = base.k_s[None, :] * (1 + 0.2 * jax.random.uniform(keys[0], (config.batch, 4)))
    b_s = base.b_s[None, :] * (1 + 0.5 * jax.random.uniform(keys[1], (config.batch, 4)))

    def car_of(k, b):
        return eqx.tree_at(lambda c: (c.k_s, c.b_s), base, (k, b))

    def spectral(k, b):
        return bgjax.spectral_ride_metrics(
            car_of(k, b), config.speed, road_class="C", tracks=tracks
        )

    def loss(k, b):
        m = spectral(k, b)
        return m["comfort_wk"] + m["tyre_load_ratio_FL"]

    forward = jax.jit(jax.vmap(spectral))
    gradient = jax.jit(jax.vmap(jax.grad(loss, argnums=(0, 1))))
    progress("compiling the spectral batch")
    jax.block_until_ready(forward(k_s, b_s))
    if config.gradient:
        jax.block_until_ready(gradient(k_s, b_s))

    # one 10 s, 1 kHz simulation and its metrics
    road = bgjax.iso8608_profile(
        jax.random.key(1), length=205.0, spacing=0.02, road_class="C", tracks=tracks
    )
    inputs = bgjax.wheel_inputs(
        road, config.speed, layout="full_car", wheelbase=2.6, time_step=1e-3, n_times=10001
    )

    @eqx.filter_jit
    def simulated(car, inputs):
        return bgjax.ride_metrics(car, bgjax.simulate(car, inputs))

    jax.block_until_ready(simulated(base, inputs))
    progress("timing spectral batch against simulate")
    speed = paired_speedup(
        lambda: jax.block_until_ready(forward(k_s, b_s)),
        lambda: jax.block_until_ready(simulated(base, inputs)),
        config.pairs,
    )
    skipped = {"speedup": None, "ratio_min": None, "ratio_max": None}
    cost = skipped
    if config.gradient:
        progress("timing gradient against forward")
        cost = paired_speedup(
            lambda: jax.block_until_ready(forward(k_s, b_s)),
            lambda: jax.block_until_ready(gradient(k_s, b_s)),
            config.pairs,
        )

    progress(f"{config.runs} time-domain runs of {config.run_seconds} s")
    spacing = 0.01
    length = config.speed * config.run_seconds + 3.0
    n_times = int(round(config.run_seconds / (spacing / config.speed))) + 1
    skip = int(round(config.transient_seconds / (spacing / config.speed)))

    @eqx.filter_jit
    def run(key):
        road = bgjax.iso8608_profile(
            key, length=length, spacing=spacing, road_class="C", tracks=tracks
        )
        inputs = bgjax.wheel_inputs(road, config.speed, layout="full_car", wheelbase=2.6,
                                    n_times=n_times)  # fmt: skip
        result = bgjax.simulate(base, inputs)
        kept = eqx.tree_at(
            lambda r: (r.ts, r.outputs), result, (result.ts[skip:], result.outputs[skip:])
        )
        return bgjax.ride_metrics(base, kept)

    samples = [run(key) for key in jax.random.split(jax.random.key(2), config.runs)] if (
        config.runs) else []  # fmt: skip
    exact = bgjax.spectral_ride_metrics(base, config.speed, road_class="C", tracks=tracks)
    accuracy = {}
    for name, value in exact.items() if samples else ():
        if name not in samples[0]:
            continue
        values = np.array([float(s[name]) for s in samples])
        mean = float(values.mean())
        error = float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else 0.0
        accuracy[name] = {
            "spectral": float(value),
            "time_domain_mean": mean,
            "standard_error": error,
            "relative_difference": mean / float(value) - 1.0,
            "difference_in_standard_errors": (mean - float(value)) / error if error else 0.0,
        }
    per_member = {
        "speedup": speed["speedup"] * config.batch,
        "ratio_min": speed["ratio_min"] * config.batch,
        "ratio_max": speed["ratio_max"] * config.batch,
        "spectral_s_per_member": speed["fast_s"] / config.batch,
        "simulate_s": speed["slow_s"],
    }
    return {
        "config": config.__dict__,
        "speed_per_member": per_member,
        "speed_raw": speed,
        "gradient_over_forward": {
            "ratio": cost["speedup"],
            "ratio_min": cost["ratio_min"],
            "ratio_max": cost["ratio_max"],
        },
        "accuracy": accuracy,
        "max_abs_difference_in_standard_errors": max(
            (abs(a["difference_in_standard_errors"]) for a in accuracy.values()), default=None
        ),
        "targets": {
            "speedup_per_member_at_least": 50.0,
            "speedup_met": per_member["speedup"] >= 50.0,
            "gradient_over_forward_at_most": 3.0,
            "gradient_met": None if cost["speedup"] is None else cost["speedup"] <= 3.0,
        },
    }


def markdown_table(results: dict) -> str:
    s, g = results["speed_per_member"], results["gradient_over_forward"]
    lines = [
        f"# {NAME}",
        "",
        "| measure | median | range |",
        "|---|---|---|",
        f"| simulate ÷ spectral, per member of a batch of {results['config']['batch']} "
        f"| {s['speedup']:.1f}× | {s['ratio_min']:.1f}–{s['ratio_max']:.1f} |",
        f"| spectral per member | {s['spectral_s_per_member'] * 1e6:.1f} µs | |",
        f"| one simulate (10 s, 1 kHz) + ride_metrics | {s['simulate_s'] * 1e3:.2f} ms | |",
        (
            f"| gradient ÷ forward | {g['ratio']:.2f} | {g['ratio_min']:.2f}–{g['ratio_max']:.2f} |"
            if g["ratio"] is not None
            else "| gradient ÷ forward | SKIP (quick) | |"
        ),
        "",
        "| metric | spectral | time domain (mean ± s.e.) | difference | in s.e. |",
        "|---|---|---|---|---|",
    ]
    for name, a in results["accuracy"].items():
        lines.append(
            f"| {name} | {a['spectral']:.5g} | {a['time_domain_mean']:.5g} ± "
            f"{a['standard_error']:.2g} | {100 * a['relative_difference']:+.2f} % "
            f"| {a['difference_in_standard_errors']:+.2f} |"
        )
    return "\n".join(lines) + "\n"


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run the benchmark and write `spectral_benchmark.json` and `.md`.

    **Arguments:**

    - `quick`: a batch of 8, 2 rounds, 2 runs of 7 s, compiled with most XLA optimisations
      off; the numbers are not representative.
    - `out_dir`: output folder; default a new timestamped folder under `out/{NAME}/`.
    - `force`: allow replacing the result files in `out_dir`.

    **Returns:** the results dict, with `"files"` naming the files written.

    Enables float64 in JAX (the benchmark is defined in float64).
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = (out / f"{NAME}.json", out / f"{NAME}.md")
    refuse_existing(names, force)
    config = Config.quick() if quick else Config()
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
    sys.exit(run_cli(main, NAME, __doc__, quick_help="batch of 8, 2 rounds, 2 short runs"))
